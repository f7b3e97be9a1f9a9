"""The ``floating-bridge-twin`` command line and ``make demo``: one module per job
(``main`` holds the parser and ``simulate``; ``cmd_*`` add their sub-commands).
May import every other layer; nothing imports it.
"""

"""CDR comparison against rclpy, which leaves alignment padding bytes uninitialised."""

from rclpy.serialization import deserialize_message


def assert_same_cdr(ours: bytes, theirs: bytes, cls, *, zero_padding: bool = True) -> None:
    """``ours`` equals ``theirs`` (rclpy's serialize_message of a ``cls`` message) byte for
    byte, except at alignment padding, which rclpy does not initialise.

    Each differing byte is proved to be padding: changing it in ``ours`` (0 -> 1, else
    -> 0, which also flips a bool) leaves the message rclpy decodes unchanged.  With
    ``zero_padding`` our padding must be zero bytes (the numpy encoders write zeros).
    """
    assert len(ours) == len(theirs), (len(ours), len(theirs))
    assert ours[:4] == theirs[:4], (ours[:4], theirs[:4])      # encapsulation header
    want = deserialize_message(theirs, cls)
    assert deserialize_message(ours, cls) == want
    for i in range(4, len(ours)):
        if ours[i] == theirs[i]:
            continue
        if zero_padding:
            assert ours[i] == 0, f'byte {i}: {ours[i]} is not zero padding'
        changed = bytearray(ours)
        changed[i] = 1 if ours[i] == 0 else 0
        try:
            same = deserialize_message(bytes(changed), cls) == want
        except Exception as err:  # noqa: BLE001 - rclpy raises several types
            raise AssertionError(f'byte {i} carries data: changing it breaks decoding '
                                 f'({err})') from err
        assert same, f'byte {i} differs from rclpy and carries data'

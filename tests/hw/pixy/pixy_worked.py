"""The worked Pixy frames (docs/devices.md §6, "Worked frames"), byte for byte, for the tests
of our codec (test_pixy_pty.py) and of the client written from the reference
(test_pixy_client.py): data only, so neither reads the other's code."""

ROW1 = bytes.fromhex("55 AA 55 AA 23 01 01 00 A0 00 64 00 14 00 0A 00")
ROW2 = bytes.fromhex("55 AA CE 00 02 00 28 00 96 00 08 00 06 00")
FORUM = bytes.fromhex("55 AA 56 AA 51 03 E3 00 11 01 AA 00 19 00 08 00 92 00")
ROW4 = bytes.fromhex("55 AA 56 AA 1F 01 0A 00 C8 00 50 00 1E 00 0C 00 D3 FF")
# The second dump in the same PXY-forum thread ("Pixy Protocol"): code 0o34 (checksum 0x01FC).
FORUM2 = bytes.fromhex("55 aa 56 aa fc 01 1c 00 10 01 a9 00 1b 00 09 00 03 00")
ZEROS = b"\x00\x00\x00\x00"

# (bytes, the blocks as (signature, x, y, w, h[, angle]), the last block's checksum)
WORKED = [
    (ROW1, [(1, 160, 100, 20, 10)], 0x0123),
    (ROW1 + ROW2, [(1, 160, 100, 20, 10), (2, 40, 150, 8, 6)], 0x00CE),
    (FORUM, [(0o343, 273, 170, 25, 8, 146)], 0x0351),
    (ROW4, [(0o12, 200, 80, 30, 12, -45)], 0x011F),
    (FORUM2, [(0o34, 272, 169, 27, 9, 3)], 0x01FC),
]

"""CRC-8/SAE-J1850 written independently of the C codec, for the host-side
tests: poly 0x1D, init 0xFF, MSB first, final xor 0xFF ("123456789" -> 0x4B)."""


def crc8_j1850(data):
    crc = 0xFF
    for b in data:
        crc ^= b
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1D) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
    return crc ^ 0xFF

"""The bytes of the MCAP records that the writer, the reader and the recovery handle directly.

MCAP 0 (https://mcap.dev/spec): a file is the magic, records, the magic; a record is an
opcode (uint8), the length of its body (uint64) and the body, little-endian. The records
that are not messages are built and parsed with `mcap.records`; these are the layouts of
the ones we pack and unpack ourselves for speed (`ucm_bringup.mcap_writer`,
`ucm_bringup.mcap_reader`, `ucm_bringup.mcap_recovery`).
"""

from __future__ import annotations

import struct

import numpy as np

MAGIC = b'\x89MCAP0\r\n'
OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE = 0x02, 0x03, 0x04, 0x05
OP_CHUNK, OP_MESSAGE_INDEX, OP_METADATA, OP_DATA_END = 0x06, 0x07, 0x0C, 0x0F
#: the head of every record: opcode, length of the body
RECORD_HEAD = struct.Struct('<BQ')
#: a Message record's head and fixed fields: opcode, record length, channel id, sequence,
#: log time, publish time (the data follow)
MESSAGE_HEADER = struct.Struct('<BQHIQQ')
MESSAGE_HEADER_SIZE = MESSAGE_HEADER.size  # 31
MESSAGE_HEADER_DTYPE = np.dtype(
    [('op', 'u1'), ('length', '<u8'), ('channel', '<u2'), ('sequence', '<u4'),
     ('log', '<u8'), ('publish', '<u8')]
)  # fmt: skip
#: a Chunk body's fixed fields: start time, end time, uncompressed size, CRC, compression
#: name length (the name, the records' length and the records follow)
CHUNK_HEAD = struct.Struct('<QQQII')
#: a chunk header giving more uncompressed bytes than this is damaged (ours: ~`chunk_size`)
LARGEST_CHUNK = 1 << 32
#: the Footer record: opcode, length, summary start, summary offset start, summary CRC
FOOTER = struct.Struct('<BQQQI')
U64_MAX = 2**64 - 1

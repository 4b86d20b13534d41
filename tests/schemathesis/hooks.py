"""Schemathesis hooks for the CalTag API: generators for the binary media types.

Loaded with SCHEMATHESIS_HOOKS=hooks (PYTHONPATH=tests/schemathesis) by tests/schemathesis/run.sh.
Bodies are a mix of well-formed .npy / PCD headers over random payloads (right and wrong
shapes, dtypes, counts) and plain random bytes, so the service's decoders see both.
"""

import struct

import schemathesis
from hypothesis import strategies as st

DTYPES = ["<i2", "<f4", "<f8", ">f4", "<c8", "<i4", "|u1", "<U3"]


def npy(descr: str, shape: tuple, payload: bytes, fortran: bool) -> bytes:
    header = "{'descr': '%s', 'fortran_order': %s, 'shape': %s, }" % (
        descr,
        "True" if fortran else "False",
        repr(tuple(shape)),
    )
    pad = 64 - (10 + len(header) + 1) % 64
    header = header + " " * pad + "\n"
    return b"\x93NUMPY\x01\x00" + struct.pack("<H", len(header)) + header.encode() + payload


npy_bodies = st.one_of(
    st.builds(
        npy,
        st.sampled_from(DTYPES),
        st.lists(st.integers(0, 40), min_size=0, max_size=4).map(tuple),
        st.binary(max_size=8192),
        st.booleans(),
    ),
    st.binary(max_size=2048),
)


def pcd(fields: list, data: str, points: int, payload: bytes) -> bytes:
    head = (
        "# .PCD v0.7\nVERSION 0.7\nFIELDS %s\nSIZE %s\nTYPE %s\nCOUNT %s\nWIDTH %d\nHEIGHT 1\n"
        "VIEWPOINT 0 0 0 1 0 0 0\nPOINTS %d\nDATA %s\n"
        % (
            " ".join(fields),
            " ".join("4" for _ in fields),
            " ".join("F" for _ in fields),
            " ".join("1" for _ in fields),
            points,
            points,
            data,
        )
    )
    return head.encode() + payload


pcd_bodies = st.one_of(
    st.builds(
        pcd,
        st.sampled_from([["x", "y", "z"], ["x", "y", "z", "intensity"], ["y", "x"]]),
        st.sampled_from(["ascii", "binary", "binary_compressed", "bogus"]),
        st.integers(0, 300),
        st.binary(max_size=4096),
    ),
    st.binary(max_size=2048),
)

schemathesis.openapi.media_type("application/x-npy", npy_bodies)
schemathesis.openapi.media_type("application/x-pcd", pcd_bodies)
schemathesis.openapi.media_type("application/octet-stream", st.binary(max_size=4096))

"""Tests of dpu_interfaces.protocol.framing: the resynchronising serial stream decoder."""

from __future__ import annotations

import numpy as np

from dpu_interfaces.protocol import ASM, StreamDecoder, decode_packet, encode_packet, frame
from tests.protocol_strategies import random_message

N_FUZZ_STREAMS = 100_000


def _pool(rng: np.random.Generator, n: int) -> list[bytes]:
    return [encode_packet(random_message(rng, i), seq_count=i % 16384) for i in range(n)]


def test_fuzz_decoder_recovers_every_intact_packet_from_1e5_streams() -> None:
    """Validation Test Description: 10^5 random and mutated byte streams (pure garbage; intact
    framed packets between garbage; packets with one byte changed; truncated packets; stray
    sync markers; some streams fed in random chunks) go through one decoder. Checked: no
    exception escapes, every call returns (no hang), the intact packets come out exactly, in
    order, and nothing else is accepted. CRC-16 detects every error burst of <= 16 bits
    (Peterson & Brown 1961), so a one-byte change is always caught; the truncated ones pass
    only with probability 2^-16 each and this seeded run has none."""
    rng = np.random.default_rng(20240505)
    pool = _pool(rng, 256)
    decoder = StreamDecoder()
    expected: list[bytes] = []
    got: list[bytes] = []
    n_mutated = 0
    for s in range(N_FUZZ_STREAMS):
        parts: list[bytes] = []
        for kind in rng.integers(0, 6, size=int(rng.integers(1, 5))):
            pkt = pool[int(rng.integers(0, len(pool)))]
            if kind == 0:
                parts.append(rng.bytes(int(rng.integers(0, 48))))
            elif kind == 1:
                parts.append(frame(pkt))
                expected.append(pkt)
            elif kind == 2:
                bad = bytearray(frame(pkt))
                j = int(rng.integers(len(ASM), len(bad)))
                bad[j] ^= int(rng.integers(1, 256))
                parts.append(bytes(bad))
                n_mutated += 1
            elif kind == 3:
                # Truncated, and the byte after the cut differs from the lost one, so random
                # garbage cannot complete the packet by chance.
                whole = frame(pkt)
                cut = int(rng.integers(1, len(whole)))
                parts.append(whole[:cut] + bytes((whole[cut] ^ 0xFF,)))
                n_mutated += 1
            elif kind == 4:
                parts.append(ASM + rng.bytes(int(rng.integers(0, 12))))
            else:
                parts.append(ASM[: int(rng.integers(1, 4))])
        stream = b"".join(parts)
        if s % 10 == 0 and stream:
            cuts = np.sort(rng.integers(0, len(stream), size=3))
            bounds = [0, *cuts.tolist(), len(stream)]
            for a, b in zip(bounds[:-1], bounds[1:], strict=True):
                got += [p.raw for p in decoder.feed(stream[a:b])]
        else:
            got += [p.raw for p in decoder.feed(stream)]
    # A trailing Ping flushes a truncated candidate left at the very end.
    tail = encode_packet(random_message(rng, 0), seq_count=0)
    got += [p.raw for p in decoder.feed(frame(tail))]
    expected.append(tail)
    assert n_mutated > N_FUZZ_STREAMS // 2
    assert len(expected) > N_FUZZ_STREAMS // 4
    assert got == expected
    assert decoder.stats.packets == len(expected)
    assert decoder.stats.crc_errors + decoder.stats.length_errors > n_mutated // 2
    assert decoder.buffered <= len(ASM) - 1


def test_one_percent_byte_corruption_keeps_untouched_packets_and_rejects_corrupted() -> None:
    """Validation Test Description: 5000 framed packets in one stream, 1 % of all bytes
    replaced by a different random byte (seeded). Every accepted packet must be byte-equal to
    an original one whose bytes were untouched (no corrupted packet accepted, by the CRC), and
    at least 99 % of the untouched packets must arrive (the issue's acceptance figure)."""
    rng = np.random.default_rng(7)
    packets = _pool(rng, 5000)
    framed = [frame(p) for p in packets]
    stream = bytearray(b"".join(framed))
    hit = rng.random(len(stream)) < 0.01
    for j in np.flatnonzero(hit):
        stream[j] ^= int(rng.integers(1, 256))
    ends = np.cumsum([len(f) for f in framed])
    starts = ends - np.array([len(f) for f in framed])
    touched = np.array([hit[a:b].any() for a, b in zip(starts, ends, strict=True)])
    untouched = {packets[i] for i in np.flatnonzero(~touched)}
    decoder = StreamDecoder()
    accepted: list[bytes] = []
    for a in range(0, len(stream), 4096):
        accepted += [p.raw for p in decoder.feed(stream[a : a + 4096])]
    assert touched.sum() > 1000
    assert set(accepted) <= untouched
    assert len(set(accepted)) >= 0.99 * len(untouched)
    assert decoder.stats.corrupt > 0


def test_decoder_reports_what_it_dropped() -> None:
    """Validation Test Description: a bad-CRC packet, a bad-length packet and 10 garbage
    bytes, then a good packet: the counters say exactly one of each and the good packet (a
    Ping whose fields are compared) is returned."""
    good = encode_packet(random_message(np.random.default_rng(1), 3), seq_count=3)
    bad_crc = bytearray(good)
    bad_crc[-1] ^= 0xFF
    bad_len = bytearray(good)
    bad_len[5] ^= 0x01
    decoder = StreamDecoder()
    out = decoder.feed(bytes(10) + frame(bytes(bad_crc)) + frame(bytes(bad_len)) + frame(good))
    assert [p.raw for p in out] == [good]
    assert out[0].message == decode_packet(good).message
    assert (decoder.stats.crc_errors, decoder.stats.length_errors) == (1, 1)
    assert decoder.stats.bytes_discarded >= 10

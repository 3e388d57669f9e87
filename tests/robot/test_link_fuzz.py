"""The link fuzz test of issue 27: 5,000 random and adversarial messages to a running robot
agent, which stays up, obeys none of them and obeys the next good client."""

from __future__ import annotations

import json
import threading
import time

import numpy as np
from tests.robot.test_link import TOKEN, _free_address, _pusher

from visavoid.robot.agent import STOP, RobotAgent
from visavoid.robot.interfaces import Command
from visavoid.robot.link import (
    MAX_HEADER_BYTES,
    MAX_PAYLOAD_BYTES,
    AgentLink,
    ClientLink,
    LinkError,
    _mac,
    decode,
    encode_command,
    encode_frame,
    encode_session,
    encode_telemetry,
)

N_MESSAGES = 5000
#: values that make any field of a command wrong (none is a valid session or seq)
WRONG = [None, True, False, "str", "", "ABC", [], {}, [1, [2]], {"a": {"b": 1}}, 1.5, -1,
         2**60, -(2**63), 1e308, "NaN", "\u0000", "\ud7ff" * 50]  # fmt: skip


class Recorder:
    """A robot that records what it is told to do (and can point a camera)."""

    def __init__(self):
        self.driven: list[Command] = []
        self.pointed: list = []

    def capture(self):
        return {"front": np.zeros((24, 32, 3), np.uint8)}

    def drive(self, command):
        self.driven.append(command)
        return command

    def point_camera(self, pan_deg, tilt_deg):
        self.pointed.append((pan_deg, tilt_deg))
        return pan_deg, tilt_deg

    def readings(self):
        return {}

    def close(self):
        pass


def signed(raw: bytes, payload: bytes = b"", token: str = TOKEN) -> list[bytes]:
    return [raw, payload, _mac(token, raw, payload)]


def _nested(rng, depth: int) -> bytes:
    opener, closer = [(b"[", b"]"), (b'{"a":', b"}"), (b'{"a":[', b"]}")][rng.integers(3)]
    body = opener * depth + b"1" + closer * depth
    if rng.random() < 0.3:  # unbalanced, or cut short
        body = body[: rng.integers(1, len(body))]
    return body


def adversarial(rng, accepted: list[list[bytes]]) -> list[list[bytes]]:
    """`N_MESSAGES` messages none of which may move the robot: random bytes, deep nesting,
    huge numbers, wrong types, bad signatures, replays, truncated and oversized parts,
    wrong part counts. Whatever carries a right signature is a replay, stale, from an
    earlier session, or malformed (a broken client that holds the token)."""
    now = time.time()
    good = json.loads(encode_command("velocity", seq=0, session="abc", v_m_s=0.3, w_rad_s=0)[0])

    def header(**over) -> bytes:
        h = dict(good, **over)
        return json.dumps(h).encode()

    def mutated() -> bytes:
        h = dict(good)
        for _ in range(rng.integers(1, 4)):
            name = list(h)[rng.integers(len(h))] if rng.random() < 0.8 else "extra"
            h[name] = WRONG[rng.integers(len(WRONG))]
        return json.dumps(h).encode()

    def one() -> list[bytes]:
        kind = rng.integers(14)
        if kind == 0:  # random bytes, one part
            return [rng.bytes(int(rng.integers(0, 6000)))]
        if kind == 1:  # a random number of random parts
            return [rng.bytes(int(rng.integers(0, 300))) for _ in range(rng.integers(1, 6))]
        if kind == 2:  # deep nesting, signed or not, alone or inside a command's field
            raw = _nested(rng, int(rng.integers(5, 2100)))
            if rng.random() < 0.5:
                raw = header(v_m_s="X").replace(b'"X"', raw)
            return signed(raw) if rng.random() < 0.5 else [raw]
        if kind == 3:  # huge numbers
            name = ["seq", "t", "issued_t", "v_m_s", "w_rad_s"][rng.integers(5)]
            number = [b"1e999", b"-1e999", b"9" * 4000, b"-" + b"9" * 3000, b"1" + b"0" * 400
                      + b".5", b"123456789012345678901"][rng.integers(6)]  # fmt: skip
            raw = header(**{name: "X"}).replace(b'"X"', number)
            return signed(raw) if rng.random() < 0.5 else [raw]
        if kind == 4:  # wrong types, signed with the replayed seq 0 (never new)
            return signed(mutated())
        if kind == 5:  # wrong types, unsigned
            return [mutated()]
        if kind == 6:  # a good command with a bad signature
            raw = header(seq=int(rng.integers(1, 10**6)), issued_t=time.time())
            other = _mac("another-token-000000", raw, b"")
            mac = [rng.bytes(32), rng.bytes(int(rng.integers(0, 64))), other][rng.integers(3)]
            return [raw, b"", mac]
        if kind == 7:  # a good command without a signature, or signed for another payload
            raw = header(seq=int(rng.integers(1, 10**6)), issued_t=time.time())
            return [raw] if rng.random() < 0.5 else [raw, b"", _mac(TOKEN, raw, b"x")]
        if kind == 8:  # replays: an accepted command again
            return list(accepted[rng.integers(len(accepted))])
        if kind == 9:  # replays of a captured command: stale, or from an earlier session
            if rng.random() < 0.5:
                raw = header(seq=int(rng.integers(10**6, 10**7)), issued_t=now - 60)
            else:
                raw = header(session="01d", seq=int(rng.integers(10**6, 10**7)))
            return signed(raw)
        if kind == 10:  # truncated header, signed or not
            raw = header()
            raw = raw[: rng.integers(0, len(raw))]
            return signed(raw) if rng.random() < 0.5 else [raw]
        if kind == 11:  # oversized header or payload (rarely: the big one is 4 MiB)
            if rng.random() < 0.995:
                raw = header(v_m_s=0.1, pad="x" * int(rng.integers(MAX_HEADER_BYTES, 6000)))
                return signed(raw)
            return signed(header(), b"x" * (MAX_PAYLOAD_BYTES + 1))
        if kind == 12:  # the other types, sent to the agent
            image = np.zeros((4, 4, 3), np.uint8)
            other = [
                encode_frame(image, camera="c", frame=0, capture_t=0, seq=0, token=TOKEN),
                encode_telemetry({"a": 1.0}, seq=0, token=TOKEN),
                encode_session("abc", seq=0, token=TOKEN),
            ][rng.integers(3)]
            return list(other)
        # wrong part counts around a good signed command (payload or extra parts)
        parts = signed(header(seq=0))
        choice = rng.integers(3)
        if choice == 0:
            return [parts[0], b"payload", parts[2]]
        if choice == 1:
            return [*parts, b"extra"]
        return [parts[0], parts[2]]

    return [one() for _ in range(N_MESSAGES)]


def test_decode_turns_every_bad_message_into_a_link_error():
    rng = np.random.default_rng(1)
    accepted = [encode_command("stop", seq=0, session="abc", token=TOKEN)]
    kinds = set()
    for parts in adversarial(rng, accepted):
        for token in (None, TOKEN):
            try:
                msg = decode(parts, expect="command", token=token)
            except LinkError:
                kinds.add("rejected")
                continue
            kinds.add("decoded")  # well-formed: replays and the like, for the agent to refuse
            assert msg.type == "command"
    assert kinds == {"rejected", "decoded"}


def test_the_agent_survives_five_thousand_adversarial_messages_and_obeys_none():
    rng = np.random.default_rng(27)
    address = _free_address()
    backend = Recorder()
    done = threading.Event()
    with AgentLink(address, token=TOKEN) as link:
        agent = RobotAgent(backend, link, rate_hz=50, watchdog_s=0.5)
        thread = threading.Thread(target=agent.run, kwargs={"stop": done.is_set}, daemon=True)
        thread.start()
        push = _pusher(address)
        try:
            # an earlier session, then the one the replays copy; both only ever stop
            accepted = [encode_command("stop", seq=0, session="01d", token=TOKEN)]
            accepted += [encode_command("stop", seq=s, session="abc", token=TOKEN)
                         for s in range(5)]  # fmt: skip
            for parts in accepted:
                push.send_multipart(parts)
            deadline = time.monotonic() + 5
            while link.accepted < len(accepted) and time.monotonic() < deadline:
                time.sleep(0.01)
            assert link.accepted == len(accepted) and link.session == "abc"
            hostile = adversarial(rng, accepted)
            t0 = time.monotonic()
            for parts in hostile:
                push.send_multipart(parts)
            deadline = time.monotonic() + 20
            while sum(link.rejected.values()) < len(hostile) and time.monotonic() < deadline:
                time.sleep(0.02)
            took_s = time.monotonic() - t0
            assert thread.is_alive()  # it stayed up
            assert sum(link.rejected.values()) == len(hostile), link.rejected.most_common(5)
            assert link.accepted == len(accepted)  # it obeyed none
            assert set(backend.driven) == {STOP} and backend.pointed == []
            assert agent.capture["width"] is None
            assert link.session == "abc"  # nobody took over
            reasons = " ".join(link.rejected)
            for word in ("signature", "not signed", "replayed", "stale", "earlier session",
                         "nests", "integer of", "Header of", "A link message has"):  # fmt: skip
                assert word in reasons, (word, link.rejected.most_common())
            # and the next good client drives
            with ClientLink(address, token=TOKEN) as client:
                deadline = time.monotonic() + 5
                while Command(0.2, 0.0) not in backend.driven and time.monotonic() < deadline:
                    client.send_command("velocity", v_m_s=0.2, w_rad_s=0.0)
                    time.sleep(0.05)
                assert Command(0.2, 0.0) in backend.driven
                assert link.session == client.session
        finally:
            push.close()
            done.set()
            thread.join(5)
    assert took_s < 15, f"5,000 messages took {took_s:.1f} s"

"""The robot link: message formats, sequence checks, authentication, hostile input, keys."""

from __future__ import annotations

import json
import logging
import re
import time

import numpy as np
import pytest
import zmq

from visavoid.robot.link import (
    MAX_HEADER_BYTES,
    MAX_PAYLOAD_BYTES,
    AgentLink,
    ClientLink,
    LinkError,
    SequenceCheck,
    _mac,
    decode,
    encode_command,
    encode_frame,
    encode_telemetry,
    free_address,
    make_keys,
)

TOKEN = "0123456789abcdef0123"


def _free_address() -> str:
    return free_address()


def _pusher(address: str):
    """A raw PUSH socket to the agent's command port (a hostile or careless client)."""
    host, port = address.rsplit(":", 1)
    ctx = zmq.Context.instance()
    sock = ctx.socket(zmq.PUSH)
    sock.setsockopt(zmq.LINGER, 0)
    sock.connect(f"{host}:{int(port) + 1}")
    return sock


def _wait_command(agent, seconds=2.0):
    return agent.recv_command(timeout_s=seconds)


def test_frames_telemetry_and_commands_round_trip():
    rng = np.random.default_rng(0)
    image = rng.integers(0, 255, (24, 32, 3), dtype=np.uint8)
    msg = decode(encode_frame(image, camera="left", frame=3, capture_t=2.5, seq=9, encoding="png"))
    assert msg.type == "frame" and msg.seq == 9 and msg.header["camera"] == "left"
    np.testing.assert_array_equal(msg.image(), image)  # PNG is lossless
    smooth = np.full((24, 32, 3), 120, np.uint8)
    jpeg = decode(encode_frame(smooth, camera="c", frame=0, capture_t=0.0, seq=0))
    assert jpeg.header["encoding"] == "jpeg" and np.abs(jpeg.image().astype(int) - 120).max() < 4
    tel = decode(encode_telemetry({"temperature_c": 21.5, "eco2_ppm": 400}, seq=1, battery_v=7.4))
    assert tel.header["readings"] == {"temperature_c": 21.5, "eco2_ppm": 400.0}
    for kind, fields in (
        ("velocity", {"v_m_s": 0.2, "w_rad_s": -0.1}),
        ("keys", {"keys": "WA"}),
        ("manoeuvre", {"manoeuvre": "up"}),
        ("stop", {}),
    ):
        parts = encode_command(kind, seq=4, session="ab12", token=TOKEN, **fields)
        assert len(parts) == 3 and parts[1] == b"" and len(parts[2]) == 32  # header, -, mac
        cmd = decode(parts, token=TOKEN)
        assert cmd.header["kind"] == kind and cmd.signed and "mac" not in cmd.header
    with pytest.raises(LinkError, match="not signed"):
        decode(encode_command("stop", seq=0, session="ab"), token=TOKEN)
    signed_frame = encode_frame(image, camera="c", frame=0, capture_t=0.0, seq=0, token=TOKEN)
    assert decode(signed_frame, token=TOKEN).signed
    assert not decode(signed_frame).signed  # no token here: nothing to check it with
    with pytest.raises(LinkError, match="signature is wrong"):
        decode(signed_frame, token="another-token-0000000")
    with pytest.raises(LinkError, match="distinct letters of W, A, S, D"):
        encode_command("keys", seq=0, session="ab", keys="WX")
    with pytest.raises(LinkError, match="out of range"):
        encode_command("velocity", seq=0, session="ab", v_m_s=50.0, w_rad_s=0.0)
    with pytest.raises(LinkError, match="uint8 RGB"):
        encode_frame(np.zeros((4, 4)), camera="c", frame=0, capture_t=0.0, seq=0)


def test_sequence_check_notices_every_loss_and_reorder():
    check = SequenceCheck()
    seqs = [s for s in range(100) if s not in (10, 11, 50)]
    seqs[20], seqs[21] = seqs[21], seqs[20]  # one swap
    results = [check.check_seq("frame:left", s) for s in seqs]
    assert check.lost == 3 + 1 and check.late == 1  # the swap looks like a gap, then a late one
    assert results.count("late") == 1
    other = SequenceCheck()
    assert other.check_seq("frame:left", 5) == "gap" and other.lost == 5


def test_ten_thousand_frames_arrive_in_order_or_their_loss_is_counted():
    address = _free_address()
    image = np.zeros((24, 32, 3), np.uint8)
    with AgentLink(address) as agent, ClientLink(address) as client:
        # wait for the subscription (PUB drops what is sent before it)
        for _ in range(200):
            agent.send_telemetry({"probe": 1.0})
            if client.recv(timeout_s=0.02) is not None:
                break
        while client.recv(timeout_s=0.05) is not None:
            pass
        n, got = 10_000, []
        for i in range(n):
            image[0, 0, 0] = i % 256
            agent.send_frame(image, camera="front", frame=i, capture_t=i / 20, encoding="png")
            if i % 500 == 499:  # let the reader keep up, as a UI polling at its frame rate
                while (msg := client.recv(timeout_s=0.0)) is not None:
                    got.append(msg)
        while (msg := client.recv(timeout_s=0.3)) is not None:
            got.append(msg)
    frames = [m for m in got if m.type == "frame"]
    assert len(frames) >= 0.99 * n, f"only {len(frames)} of {n} frames arrived on loopback"
    assert frames[-1].seq == n - 1 and frames[-1].image()[0, 0, 0] == (n - 1) % 256
    # every frame either arrived in order or was counted lost
    check = SequenceCheck()
    assert all(check.check(m) != "late" for m in frames) and client.sequence.late == 0
    assert len(frames) + check.lost == n
    assert [m.header["frame"] for m in frames] == [m.seq for m in frames]


def signed(raw: bytes, payload: bytes = b"", token: str = TOKEN) -> list[bytes]:
    """`[raw, payload, mac]`: any bytes, signed as a holder of the token would sign them."""
    return [raw, payload, _mac(token, raw, payload)]


def _hostile(valid: list[bytes], stale: list[bytes], old_session: list[bytes]) -> list[list]:
    """A thousand malformed or hostile command messages, cycling through kinds of harm.
    Most are signed with the token (a careless or broken client that holds it), so that
    what comes after the signature check is tried too."""

    def header(**over):
        h = json.loads(valid[0])
        h.update(over)
        return signed(json.dumps(h).encode())

    cases = [
        signed(valid[0][: len(valid[0]) // 2]),  # truncated
        signed(b"\xff\xfe not json"),
        signed(b"[1, 2, 3]"),
        signed(b"{" + b" " * (MAX_HEADER_BYTES + 10) + b"}"),  # oversized header
        signed(b"[" * 2000 + b"]" * 2000),  # nested deeper than the JSON decoder recurses
        [valid[0], b"", valid[2], b"fourth"],
        signed(valid[0], b"a payload on a command"),
        [valid[0], b"", valid[2][:16]],  # truncated signature
        header(v=99),
        header(type="launch"),
        header(seq=-1),
        header(seq="7"),
        header(seq=True),
        signed(valid[0].replace(b'"stop"', b'"velocity", "v_m_s": NaN, "w_rad_s": 0')),
        signed(valid[0].replace(b'"seq":0', b'"seq":1e999')),
        header(issued_t=10**17),
        header(seq=10**40),
        header(kind="velocity", v_m_s=1e9, w_rad_s=0.0),
        header(kind="velocity", v_m_s="fast", w_rad_s=0.0),
        header(kind="self-destruct"),
        header(kind="keys", keys="WWWW"),
        header(kind="manoeuvre", manoeuvre="loop"),
        header(extra="field"),
        header(session="NOT-HEX"),
        [valid[0], b"", b"\0" * 32],  # wrong signature
        [valid[0]],  # no signature
        signed(valid[0], token="another-token-0000000"),
        valid,  # a replay of the accepted command
        stale,
        old_session,
        [],
    ]
    out = []
    while len(out) < 1000:
        out.extend(cases)
    out = out[:998]
    out.append(signed(valid[0], b"x" * (MAX_PAYLOAD_BYTES + 1)))  # oversized payload
    out.append(header(type="frame"))
    return out


def test_the_agent_survives_a_thousand_hostile_messages_and_obeys_none(caplog):
    address = _free_address()
    with AgentLink(address, token=TOKEN) as agent:
        push = _pusher(address)
        try:
            old = encode_command("stop", seq=0, session="01d", token=TOKEN)
            push.send_multipart(old)
            assert _wait_command(agent).header["session"] == "01d"
            valid = encode_command("stop", seq=0, session="abc", token=TOKEN)
            push.send_multipart(valid)
            assert _wait_command(agent).header["session"] == "abc"
            stale = encode_command(
                "stop", seq=5, session="abc", token=TOKEN, issued_t=time.time() - 60
            )
            old_again = encode_command("stop", seq=9, session="01d", token=TOKEN)
            hostile = _hostile(valid, stale, old_again)
            sent = 0
            with caplog.at_level(logging.WARNING, logger="visavoid.link"):
                for parts in hostile:
                    if parts:  # an empty multipart message cannot be sent
                        push.send_multipart(parts)
                        sent += 1
                obeyed = []
                while (cmd := agent.recv_command(timeout_s=1.0)) is not None:
                    obeyed.append(cmd)
                # over a second later (the last wait), one more: its line counts those not logged
                time.sleep(0.2)
                push.send_multipart([b"{}"])
                assert agent.recv_command(timeout_s=0.5) is None
            assert obeyed == []
            assert sum(agent.rejected.values()) == sent + 1 and sent >= 960
            # every one counted, but logged at most once a second, with the count of the rest
            lines = [r.message for r in caplog.records if "rejected a command" in r.message]
            assert 2 <= len(lines) <= 4, lines
            unlogged = [int(n) for n in re.findall(r"\((\d+) more rejected since", " ".join(lines))]
            assert len(lines) + sum(unlogged) == sent + 1
            reasons = " ".join(agent.rejected)
            for word in ("not UTF-8 JSON", "signature", "not signed", "replayed", "stale",
                         "Protocol version", "nests", "integer of"):  # fmt: skip
                assert word in reasons, word
            # and it still obeys the next good command
            push.send_multipart(
                encode_command("velocity", seq=1, session="abc", token=TOKEN, v_m_s=0.2, w_rad_s=0)
            )
            cmd = _wait_command(agent)
            assert cmd.header["kind"] == "velocity" and agent.accepted == 3
        finally:
            push.close()


def test_token_and_bind_policy():
    address = _free_address()
    with pytest.raises(LinkError, match=r"Refusing to bind 0\.0\.0\.0 without authentication"):
        AgentLink(address.replace("127.0.0.1", "0.0.0.0"))
    with pytest.raises(LinkError, match="at least 16 characters"):
        AgentLink(address, token="short")
    with pytest.raises(LinkError, match="tcp://HOST:PORT"):
        AgentLink("ipc:///tmp/x")
    with AgentLink(address, token=TOKEN) as agent:
        with ClientLink(address, token="wrong-token-0000000") as intruder:
            intruder.send_command("velocity", v_m_s=0.3, w_rad_s=0.0)
            assert agent.recv_command(timeout_s=1.0) is None
        assert any("signature" in r for r in agent.rejected)
        with ClientLink(address, token=TOKEN) as client:
            client.send_command("keys", keys="W")
            cmd = agent.recv_command(timeout_s=2.0)
            assert cmd is not None and cmd.header["keys"] == "W"


def test_curve_keys_let_only_the_known_client_in(tmp_path):
    keys = make_keys(tmp_path / "keys")
    assert keys["server"].stat().st_mode & 0o077 == 0  # secrets readable by the owner only
    allowed = tmp_path / "allowed"
    allowed.mkdir()
    (allowed / "client.key").write_bytes(keys["client_public"].read_bytes())
    stranger = make_keys(tmp_path / "stranger")
    address = _free_address()
    with AgentLink(
        address.replace("127.0.0.1", "0.0.0.0"), server_key=keys["server"], client_keys=allowed
    ) as agent:
        with ClientLink(
            address, server_public=keys["server_public"], client_key=stranger["client"]
        ) as other:
            other.send_command("stop")
            assert agent.recv_command(timeout_s=1.0) is None  # never gets through
        with ClientLink(
            address, server_public=keys["server_public"], client_key=keys["client"]
        ) as client:
            client.send_command("manoeuvre", manoeuvre="up")
            cmd = agent.recv_command(timeout_s=3.0)
            assert cmd is not None and cmd.header["manoeuvre"] == "up"
            for _ in range(100):
                agent.send_telemetry({"battery": 1.0})
                msg = client.recv(timeout_s=0.05)
                if msg is not None and msg.type == "telemetry":
                    break
            assert msg is not None and msg.type == "telemetry"
            # the notice sent as the command was taken can go out before the subscription's
            # handshake is done (a slow joiner, under load); the agent repeats it each second
            for _ in range(60):
                if client.controlling:
                    break
                agent.send_telemetry({"battery": 1.0})
                client.recv(timeout_s=0.05)
            assert client.controlling and client.superseded_by is None  # the agent said so
    with pytest.raises(LinkError, match="not found"):
        AgentLink(address, server_key=tmp_path / "none.key_secret", client_keys=allowed)


def test_the_client_reconnects_by_itself_when_the_agent_comes_back():
    address = _free_address()
    image = np.zeros((8, 8, 3), np.uint8)

    def frames_arrive(agent, client) -> bool:
        for i in range(200):
            agent.send_frame(image, camera="front", frame=i, capture_t=0.0)
            if client.recv(timeout_s=0.02) is not None:
                return True
        return False

    with ClientLink(address) as client:
        with AgentLink(address) as first:
            assert frames_arrive(first, client)
        time.sleep(0.2)
        with AgentLink(address) as second:  # the robot restarted
            assert frames_arrive(second, client)
            client.send_command("stop")
            assert second.recv_command(timeout_s=2.0) is not None


def test_keys_command_writes_pairs_and_will_not_overwrite_them(tmp_path, capsys):
    from visavoid.cli import main

    out = tmp_path / "k"
    assert main(["keys", "--out", str(out)]) == 0
    names = sorted(p.name for p in out.iterdir())
    assert names == ["client.key", "client.key_secret", "server.key", "server.key_secret"]
    before = (out / "server.key_secret").read_bytes()
    assert main(["keys", "--out", str(out)]) == 2
    assert "--force" in capsys.readouterr().err
    assert (out / "server.key_secret").read_bytes() == before
    assert main(["keys", "--out", str(out), "--force"]) == 0
    assert (out / "server.key_secret").read_bytes() != before

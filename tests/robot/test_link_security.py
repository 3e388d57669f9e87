"""Issue 27's repros on the robot link: each fails on d22c597 and passes now.

Only the API that the link had before is used here (no signing helpers), so that the same
file runs against the old code."""

from __future__ import annotations

import json
import logging
import time

import pytest
import zmq
from tests.robot.test_link import TOKEN, _free_address, _pusher

from visavoid.robot.link import (
    AgentLink,
    ClientLink,
    LinkError,
    decode,
    encode_command,
    encode_telemetry,
)

NESTED = b"[" * 2000 + b"]" * 2000  # 4,000 bytes: RecursionError in the JSON decoder


def _with_header(parts: list[bytes], **over) -> list[bytes]:
    h = json.loads(parts[0])
    h.update(over)
    return [json.dumps(h).encode()]


def test_a_header_nested_2000_deep_is_a_link_error_not_a_crash():
    with pytest.raises(LinkError, match="deep"):
        decode([NESTED])
    with pytest.raises(LinkError):
        decode([b'{"a":' * 1000 + b"1" + b"}" * 1000])


@pytest.mark.parametrize("token", [None, TOKEN], ids=["no-token", "token"])
def test_the_agent_survives_the_nested_header_and_obeys_the_next_command(token):
    address = _free_address()
    with AgentLink(address, token=token) as agent, ClientLink(address, token=token) as client:
        push = _pusher(address)
        try:
            push.send_multipart([NESTED])
            push.send_multipart([NESTED, b""])
            assert agent.recv_command(timeout_s=0.5) is None
            assert sum(agent.rejected.values()) == 2
            client.send_command("velocity", v_m_s=0.1, w_rad_s=0.0)
            cmd = agent.recv_command(timeout_s=2.0)
            assert cmd is not None and cmd.header["v_m_s"] == 0.1
        finally:
            push.close()


def test_the_client_survives_the_nested_header_from_an_agent():
    """The same message from an agent killed the UI's receiving thread."""
    address = _free_address()
    ctx = zmq.Context.instance()
    pub = ctx.socket(zmq.PUB)  # a hostile or broken agent
    pub.setsockopt(zmq.LINGER, 0)
    pub.bind(address)
    try:
        with ClientLink(address) as client:
            for i in range(200):  # wait for the subscription
                pub.send_multipart(encode_telemetry({"probe": 1.0}, seq=i))
                if client.recv(timeout_s=0.02) is not None:
                    break
            while client.recv(timeout_s=0.05) is not None:
                pass
            pub.send_multipart([NESTED])
            pub.send_multipart([b'{"v": 1e999999, "type": "telemetry"}'])
            pub.send_multipart(encode_telemetry({"after": 2.0}, seq=1000))
            msg = client.recv(timeout_s=2.0)
            assert msg is not None and msg.header["readings"] == {"after": 2.0}
            assert sum(client.rejected.values()) == 2
    finally:
        pub.close()


def test_huge_numbers_and_wrong_types_are_rejected_not_a_crash():
    """A 3,900-digit `issued_t` passed every type check and then raised OverflowError in
    the agent's age check."""
    good = encode_command("stop", seq=0, session="ab")
    for over in ({"issued_t": 10**3900}, {"seq": 10**3000}, {"t": [1]}, {"session": 5}):
        with pytest.raises(LinkError):
            decode(_with_header(good, **over))
    address = _free_address()
    with AgentLink(address) as agent:
        push = _pusher(address)
        try:
            push.send_multipart(_with_header(good, issued_t=10**3900))
            push.send_multipart(_with_header(good, issued_t=-(10**3900)))
            assert agent.recv_command(timeout_s=0.5) is None
            assert sum(agent.rejected.values()) == 2
            push.send_multipart(encode_command("stop", seq=1, session="ab"))
            assert agent.recv_command(timeout_s=2.0) is not None
        finally:
            push.close()


def _drives(agent, client, **fields) -> bool:
    """Whether the agent takes one command from `client`."""
    client.send_command("velocity", **(fields or {"v_m_s": 0.1, "w_rad_s": 0.0}))
    cmd = agent.recv_command(timeout_s=1.0)
    return cmd is not None and cmd.header["session"] == client.session


def test_an_unauthenticated_second_client_cannot_take_the_robot_over():
    """Without a token, one `stop` from a second client used to end the first client's
    session; the first client's commands were then rejected as replayed, silently."""
    address = _free_address()
    with AgentLink(address) as agent, ClientLink(address) as first:
        assert _drives(agent, first)
        with ClientLink(address) as second:
            second.send_command("stop")
            assert agent.recv_command(timeout_s=0.5) is None  # refused: someone drives
            assert any("Another client" in reason for reason in agent.rejected)
            for _ in range(3):
                assert _drives(agent, first)  # the first client still drives


def test_with_a_token_a_new_session_takes_over_and_the_old_client_is_told():
    address = _free_address()
    with AgentLink(address, token=TOKEN) as agent, ClientLink(address, token=TOKEN) as first:
        time.sleep(0.2)  # let the subscriptions settle
        assert _drives(agent, first)
        with ClientLink(address, token=TOKEN) as second:
            time.sleep(0.2)
            assert _drives(agent, second)
            notices = []
            deadline = time.monotonic() + 2.0
            while first.superseded_by is None and time.monotonic() < deadline:
                msg = first.recv(timeout_s=0.1)
                if msg is not None and msg.type == "session":
                    notices.append(msg.header["session"])
            assert first.superseded_by == second.session, notices
            assert not first.controlling
            # the first client's commands no longer drive
            first.send_command("velocity", v_m_s=0.1, w_rad_s=0.0)
            assert agent.recv_command(timeout_s=0.5) is None


def test_rejected_messages_are_all_counted_but_logged_at_most_once_a_second(caplog):
    address = _free_address()
    with AgentLink(address) as agent:
        push = _pusher(address)
        try:
            with caplog.at_level(logging.WARNING, logger="visavoid.link"):
                for _ in range(300):
                    push.send_multipart([b"not json"])
                t0 = time.monotonic()
                while sum(agent.rejected.values()) < 300 and time.monotonic() - t0 < 5:
                    agent.recv_command(timeout_s=0.1)
            assert sum(agent.rejected.values()) == 300
            lines = [r for r in caplog.records if "rejected a command" in r.message]
            assert 1 <= len(lines) <= 1 + int(time.monotonic() - t0), len(lines)
        finally:
            push.close()

"""Nobody gets in where they do not belong, and no bad client breaks a session: one real
server on loopback, a participant per test."""

import asyncio
import json
import urllib.error
import urllib.request

import pytest
import websockets

from mpc_koopman.serve.messages import BURST, MAX_BYTES
from tests.serve.helpers import TIMEOUT, Server, free_port, make_study, run, serve_hub, token_of

N = 12  # participants: one per test below


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    root = tmp_path_factory.mktemp("online")
    port = free_port()
    study, rows = make_study(root, port, count=N)
    admin = (root / "admin.txt").read_text().strip().rsplit("/", 1)[1]
    with Server(serve_hub(root, port), port) as srv:
        srv.root, srv.rows, srv.admin, srv.free = root, rows, admin, list(rows)
        yield srv


def take(server):
    """A participant no other test has used: (participant, token)."""
    row = server.free.pop()
    return row["participant"], token_of(row)


def get(server, path):
    try:
        with urllib.request.urlopen(server.url(path), timeout=TIMEOUT) as r:
            return r.status, r.read(), dict(r.headers)
    except urllib.error.HTTPError as e:
        return e.code, e.read(), dict(e.headers)


class Session:
    """A participant's socket, driven to their first trial."""

    def __init__(self, server, token, origin=None):
        self.server, self.token, self.seq = server, token, 0
        self.origin = origin or f"http://127.0.0.1:{server.port}"

    async def __aenter__(self):
        # (an unbounded queue: a test that reads no frames for a while never stalls the close)
        self.ws = await websockets.connect(self.server.ws(self.token), origin=self.origin,
                                           max_queue=None)
        return self

    async def __aexit__(self, *exc):
        await self.ws.close()

    async def send(self, kind, **fields):
        self.seq += 1
        await self.ws.send(json.dumps({"type": kind, "seq": self.seq, **fields}))

    async def recv(self):
        return json.loads(await asyncio.wait_for(self.ws.recv(), TIMEOUT))

    async def to_trial(self):
        while True:
            m = await self.recv()
            if m["type"] == "consent":
                await self.send("consent", accept=True)
            elif m["type"] in ("instructions", "pause"):
                await self.send("continue", stage=m["stage"])
            elif m["type"] == "trial":
                self.stage = m["stage"]
                return m

    async def frames_until(self, test):
        """Frames until one passes ``test``; returns it."""
        async with asyncio.timeout(TIMEOUT):
            while True:
                m = await self.recv()
                if m["type"] == "frame" and test(m):
                    return m

    async def steer(self, u):
        """Send ``u`` as the next input; returns the first frame that flies it."""
        await self.send("input", t=1.0, stage=self.stage, frame=0, u=u, keys=[0, 0])
        return await self.frames_until(lambda m: m["u"] == u)


def good(seq, u=(0.5, 0.0), stage=1):
    return json.dumps({"type": "input", "seq": seq, "t": 1.0, "stage": stage, "frame": 0,
                       "u": list(u), "keys": [0, 0]})


# -- HTTP -------------------------------------------------------------------------------------
def test_a_wrong_or_missing_token_gets_the_same_bare_403(server):
    participant_token = token_of(server.rows[0])
    answers = [get(server, p) for p in (
        "/", "/s/", "/s/nope", "/s/" + "A" * 43, "/admin/nope", f"/admin/{participant_token}",
        f"/admin/{participant_token}/status", f"/s/{server.admin}", "/s/..%2F..%2Fonline.json")]
    codes = {code for code, _, _ in answers}
    assert codes <= {403, 404} and 403 in codes
    bodies = {body for code, body, _ in answers if code == 403}
    assert bodies == {b"Forbidden"}  # nothing about which part was wrong
    assert not any(b"P0" in body for _, body, _ in answers)


def test_a_participants_link_gives_the_page_with_strict_headers(server):
    status, body, headers = get(server, f"/s/{token_of(server.rows[0])}")
    assert status == 200 and b"/static/page.js" in body
    assert headers["cache-control"] == "no-store"
    assert headers["referrer-policy"] == "no-referrer"
    assert "script-src 'self'" in headers["content-security-policy"]
    assert get(server, "/static/page.js")[0] == 200


def test_the_admin_view_needs_the_admin_token(server):
    status, body, _ = get(server, f"/admin/{server.admin}/status")
    status_page = get(server, f"/admin/{server.admin}")[0]
    data = json.loads(body)
    assert (status, status_page) == (200, 200)
    assert sorted(data["participants"]) == sorted(r["participant"] for r in server.rows)
    assert {"p50_ms", "p99_ms", "missed"} <= set(data["tick"])


# -- the handshake ----------------------------------------------------------------------------
@pytest.mark.parametrize("case", ["wrong token", "admin token", "no origin", "foreign origin",
                                  "traversal"])
def test_a_socket_without_a_token_or_from_another_site_is_refused_403(server, case):
    token = token_of(server.rows[0])
    url = {"wrong token": server.ws("x" * 43), "admin token": server.ws(server.admin),
           "traversal": server.ws("..%2F..%2Fonline")}.get(case, server.ws(token))
    origin = {"no origin": None, "foreign origin": "http://evil.example"}.get(
        case, f"http://127.0.0.1:{server.port}")

    async def attempt():
        with pytest.raises(websockets.InvalidStatus) as info:
            async with websockets.connect(url, origin=origin):
                pass
        return info.value.response.status_code

    assert run(attempt()) == 403
    assert not (server.root / "online" / "live" / "x").exists()


def test_one_participant_cannot_open_two_live_sessions(server):
    pid, token = take(server)

    async def scenario():
        async with Session(server, token) as first:
            await first.to_trial()
            async with websockets.connect(server.ws(token), origin=first.origin) as second:
                m = json.loads(await asyncio.wait_for(second.recv(), TIMEOUT))
                with pytest.raises(websockets.ConnectionClosed) as closed:
                    await asyncio.wait_for(second.recv(), TIMEOUT)
            frame = await first.steer([0.25, 0.0])  # the first one flies on
            return m, closed.value.rcvd.code, frame

    refused, code, frame = run(scenario())
    assert refused["type"] == "refused" and "another window" in refused["reason"]
    assert code == 4409 and frame["u"] == [0.25, 0.0]


# -- bad messages -----------------------------------------------------------------------------
def _bad_messages(case, stage):
    pad = "x" * MAX_BYTES
    return {
        "malformed": ["not json", "{", '{"type": "input"}', '{"type": "fly", "seq": 99}',
                      good(99, stage=stage)[:-1] + ', "extra": 1}',
                      good(99, stage=stage).replace("0.5", "NaN"),
                      good(99, stage=stage).replace("0.5", "1e999"),
                      good(99, stage=stage).replace("0.5", '"0.5"')],
        "oversized": [good(99, stage=stage)[:-1] + f', "pad": "{pad}"' + "}",
                      json.dumps({"type": "pong", "seq": 99, "s": 1, "t": 1, "x": pad * 20})],
        "out_of_range": [good(99, (2.0, 0.0), stage), good(99, (0.0, -1.5), stage),
                         good(99, (0.1, 0.1, 0.1), stage),
                         good(99, stage=stage).replace('"keys": [0, 0]', '"keys": [3, 0]'),
                         good(99, stage=stage).replace('"t": 1.0', '"t": -1.0'),
                         json.dumps({"type": "consent", "seq": 99, "accept": False})],
    }[case]


@pytest.mark.parametrize("case", ["malformed", "oversized", "out_of_range"])
def test_bad_messages_are_dropped_counted_and_change_nothing(server, case):
    pid, token = take(server)

    async def scenario():
        async with Session(server, token) as s:
            await s.to_trial()
            await s.steer([0.5, 0.0])
            bad = _bad_messages(case, s.stage)
            for raw in bad:
                await s.ws.send(raw)
            s.seq = 1000
            frame = await s.steer([0.75, 0.0])  # a good one after them is flown
            dropped = dict(server.hub.live[pid].guard.dropped)
            return bad, frame, dropped

    bad, frame, dropped = run(scenario())
    assert dropped == {case: len(bad)}
    assert frame["u"] == [0.75, 0.0] and frame["type"] == "frame"


def test_replayed_messages_are_dropped(server):
    pid, token = take(server)

    async def scenario():
        async with Session(server, token) as s:
            await s.to_trial()
            await s.steer([0.5, 0.0])
            s.seq = 500
            await s.steer([0.25, 0.0])
            for seq in (500, 499, 3):  # the same and older sequence numbers
                await s.ws.send(good(seq, (1.0, 0.0), s.stage))
            frame = await s.steer([0.125, 0.0])
            guard = server.hub.live[pid].guard
            return frame, dict(guard.dropped)

    frame, dropped = run(scenario())
    assert dropped == {"replayed": 3} and frame["u"] == [0.125, 0.0]


def test_a_flood_is_cut_to_the_rate_and_breaks_no_other_session(server):
    (pid, token), (other, other_token) = take(server), take(server)
    sent = 10 * BURST

    async def scenario():
        async with Session(server, token) as s, Session(server, other_token) as o:
            await s.to_trial()
            await o.to_trial()
            await s.steer([0.5, 0.0])
            await asyncio.sleep(BURST / server.hub.message_rate)  # the bucket full again
            for k in range(sent):
                await s.ws.send(good(10_000 + k, (0.0, 0.5), s.stage))
            frame = await o.steer([0.25, 0.0])
            await asyncio.sleep(0.2)
            return frame, server.hub.live[pid].guard, server.hub.live[other].guard

    frame, guard, other_guard = run(scenario())
    assert sent // 2 <= guard.dropped["too_frequent"] < sent  # (the bucket refills meanwhile)
    assert set(guard.dropped) == {"too_frequent"}
    assert not other_guard.dropped and frame["u"] == [0.25, 0.0]


# -- resuming ---------------------------------------------------------------------------------
def test_a_dropped_connection_keeps_the_trial_as_aborted_and_flies_it_again(server):
    pid, token = take(server)

    async def scenario():
        async with Session(server, token) as s:
            first = await s.to_trial()
            await s.steer([0.6, 0.0])
            await s.frames_until(lambda m: m["t"] >= 10)
        await asyncio.sleep(0.3)
        async with Session(server, token) as s:
            again = await s.to_trial()
        return first, again

    first, again = run(scenario())
    # (the second visit leaves mid-trial too: its cut, if any steps were flown, is .2)
    aborted = sorted((server.root / "online" / "aborted" / pid).glob("*.npz"))
    assert aborted[0].name == "training-none-000.1.npz"
    assert [p.name for p in aborted[1:]] in ([], ["training-none-000.2.npz"])
    from mpc_koopman.rollout import TrialRecord

    rec = TrialRecord.load(aborted[0])
    assert rec.outcome == "aborted" and rec.steps >= 10 and rec.participant == pid
    assert "latency" in rec.extra
    assert (again["seed"], again["header"]) == (first["seed"], first["header"])
    assert again["x"] == first["x"]  # flown again from its start
    assert not (server.root / "trials" / pid).exists() or not any(
        (server.root / "trials" / pid).iterdir())

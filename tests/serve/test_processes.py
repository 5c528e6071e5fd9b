"""Nothing lost, nobody twice: two server processes share one study folder, a participant
live in one is refused by the other, and a server killed with SIGKILL mid-trial loses no
finished trial: its participant resumes in the other process, and everyone resumes in a
server started again on the folder."""

import asyncio

from mpc_koopman.rollout import TrialRecord
from mpc_koopman.serve import SessionOptions
from tests.serve.helpers import (
    TIMEOUT,
    Client,
    Process,
    Server,
    free_port,
    make_study,
    run,
    serve_hub,
    token_of,
)

PACE = 200.0  # fast trials: a 120-step trial is 0.6 s


def test_two_processes_share_a_folder_and_a_killed_one_loses_nothing(tmp_path):
    port_a, port_b = free_port(), free_port()
    root = tmp_path / "online"
    _, rows = make_study(root, port_a, count=2,
                         session=SessionOptions(training_minutes=5.0, max_steps=120,
                                                result_frames=0))
    (p1, t1), (p2, t2) = ((r["participant"], token_of(r)) for r in rows)
    a = Process(root, port_a, "--pace", str(PACE))
    try:
        with Server(serve_hub(root, port_b, pace=PACE), port_b) as b:
            one = Client(a.ws(t1))
            two = Client(b.ws(t2))

            async def scenario():
                flying = [asyncio.create_task(c.run()) for c in (one, two)]
                async with asyncio.timeout(TIMEOUT):
                    while one.trial is None or two.trial is None:
                        await asyncio.sleep(0.01)
                    # P01 is live in A: B refuses them (the lock is the folder's)
                    refused = await Client(b.ws(t1)).run()
                    while not (one.trial["header"].endswith("trial 2")
                               and one.messages[-1]["type"] == "frame"
                               and one.messages[-1]["t"] > 5):
                        await asyncio.sleep(0.005)
                    cut = dict(one.trial)  # (u = 0.6 flies all 120 steps: 0.57 s to go)
                    await asyncio.to_thread(a.kill)
                    await asyncio.wait(flying[:1], timeout=TIMEOUT)
                    # the lock went with the process: P01 resumes in B
                    again = Client(b.ws(t1), stop_after=lambda kind, m: kind == "trial")
                    resumed = await again.run()
                    flying[1].cancel()  # P02 leaves B mid-trial
                    await asyncio.wait(flying[1:], timeout=TIMEOUT)
                    return refused, cut, resumed

            refused, cut, resumed = run(scenario())
        assert refused["type"] == "refused"
        finished = sorted((root / "trials" / p1).glob("*.npz"))
        assert [p.name for p in finished] == ["training-none-000.npz"]
        TrialRecord.load(finished[0])  # whole, readable
        assert (resumed["header"], resumed["seed"], resumed["x"]) == (
            cut["header"], cut["seed"], cut["x"])  # the trial cut off, from its start
        # a server started again on the folder (a new hub reads it): everyone resumes
        a.stop()
        port_c = free_port()
        with Server(serve_hub(root, port_c, pace=PACE), port_c) as c:
            back = {pid: run(Client(c.ws(token), stop_after=lambda kind, m: kind == "trial").run())
                    for pid, token in ((p1, t1), (p2, t2))}
        assert back[p1]["seed"] == cut["seed"]
        done2 = len(list((root / "trials" / p2).glob("*.npz")))
        assert back[p2]["header"] == f"Training, trial {done2 + 1}"
        assert any((root / "online" / "aborted" / p2).glob("training-none-*.npz"))
        assert not list(root.rglob(".*.part"))
    finally:
        a.stop()

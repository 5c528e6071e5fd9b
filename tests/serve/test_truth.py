"""What a trial file says is what flew: several sessions at once through the server (their
landers in one vector environment, trials starting and ending beside the ticks, a reload in
between), and each trial file's states are what its own inputs give from its seed, to the
bit, in a lander of its own."""

import asyncio

import numpy as np

from mpc_koopman.rollout import TrialRecord
from mpc_koopman.serve import SessionOptions
from mpc_koopman.serve.hub import MIN_BATCH
from tests.serve.helpers import (
    TASK,
    TIMEOUT,
    Client,
    Server,
    free_port,
    make_study,
    run,
    serve_hub,
    token_of,
)

SESSION = SessionOptions(training_minutes=0.1, max_steps=120, result_frames=3)


def test_every_trial_file_replays_from_its_seed_and_inputs(tmp_path):
    port = free_port()
    root = tmp_path / "online"
    _, rows = make_study(root, port, count=MIN_BATCH, session=SESSION)
    hub = serve_hub(root, port, pace=200.0)
    flyers = rows[:4]

    def user(i):
        return lambda trial, m: ([0.45 + 0.1 * i, 0.15 * (i - 1.5)], [0, 0])

    with Server(hub, port) as server:
        async def scenario():
            clients = [Client(server.ws(token_of(r)), user(i)) for i, r in enumerate(flyers)]
            tasks = [asyncio.create_task(c.run()) for c in clients]
            reloaded = False
            async with asyncio.timeout(TIMEOUT):
                while min(len(list((root / "trials" / r["participant"]).glob("*.npz")))
                          for r in flyers) < 2:
                    await asyncio.sleep(0.02)
                    if not reloaded and len(clients[0].messages) > 150:
                        reloaded = True  # a reload: the first leaves and comes back
                        tasks[0].cancel()
                        await asyncio.wait(tasks[:1])
                        clients[0] = Client(server.ws(token_of(flyers[0])), user(0))
                        tasks[0] = asyncio.create_task(clients[0].run())
            for t in tasks:
                t.cancel()
            await asyncio.wait(tasks)

        run(scenario())
        assert hub.hangar is not None and hub.hangar.vector is not None
    files = sorted(root.glob("trials/*/*.npz")) + sorted(root.glob("online/aborted/*/*.npz"))
    assert len(files) >= 2 * len(flyers)
    env = TASK.make_env(max_steps=SESSION.max_steps)
    for path in files:
        rec = TrialRecord.load(path)
        x, _ = env.reset(seed=rec.seed)
        states = [x]
        for u in rec.U_applied:
            states.append(env.step(u)[0])
        np.testing.assert_array_equal(np.array(states), rec.X, err_msg=str(path))

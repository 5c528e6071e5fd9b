"""The engine is the same: a synthetic pilot flying over a websocket (zero latency: the
lockstep hub) writes, bit for bit in states and inputs, the trial files the same pilot writes
through `mpc-koopman study` (its engine, run_study) with the same seeds."""

import numpy as np

from mpc_koopman.pilots import make_population
from mpc_koopman.rollout import TrialRecord
from mpc_koopman.serve import SessionOptions
from mpc_koopman.study import StudyConfig, run_study
from tests.serve.helpers import (
    TASK,
    Client,
    Server,
    free_port,
    make_study,
    pilot_user,
    run,
    serve_hub,
    token_of,
)

# streak 1 ends training at the first success; max_training high enough that the study
# never stops training sooner than the session does (the session has no such cap)
PROTOCOL = {"participants": 2, "trials": 1, "observed": 2, "general": 1, "streak": 1,
            "max_training": 200}


def test_a_pilot_online_writes_the_studys_trial_files(tmp_path):
    # the study `mpc-koopman study` runs (run_study; its report and figures left out)
    config = StudyConfig(**PROTOCOL)
    synthetic = tmp_path / "synthetic"
    run_study(config, TASK, synthetic, progress=False)
    people = make_population(config.seed, n=config.participants, n_general=config.general,
                             dt=TASK.dt, population=config.population, traits=config.traits)
    p01 = next(p for p in people.individuals if p.id == "P01")

    port = free_port()
    online = tmp_path / "online"
    models = online / "online" / "models"
    models.mkdir(parents=True)
    for group in ("general", "expert"):
        (models / f"{group}.npz").write_bytes((synthetic / "models" / f"{group}.npz").read_bytes())
    _, rows = make_study(
        online, port, count=1, config=config.to_dict(),
        session=SessionOptions(training_minutes=1000.0, result_frames=0),
        models={g: f"online/models/{g}.npz" for g in ("general", "expert")})
    hub = serve_hub(online, port, lockstep=True)
    with Server(hub, port) as server:
        end = run(Client(server.ws(token_of(rows[0])), pilot_user(p01.traits)).run())
    assert end["type"] == "done" and end["code"] == rows[0]["completion_code"]

    ours = sorted((online / "trials" / "P01").glob("*.npz"))
    theirs = sorted((synthetic / "trials" / "P01").glob("*.npz"))
    assert [p.name for p in ours] == [p.name for p in theirs]
    assert any(p.name.startswith("paradigm-individual") for p in ours)
    for a, b in zip(ours, theirs):
        ra, rb = TrialRecord.load(a), TrialRecord.load(b)
        assert (ra.seed, ra.outcome) == (rb.seed, rb.outcome), a.name
        for k in ("X", "U_user", "U_opt", "U_applied"):
            np.testing.assert_array_equal(getattr(ra, k), getattr(rb, k), err_msg=a.name)
        assert len(ra.extra["latency"]["input_age_ms"]) == ra.steps  # and it carries latency

"""`mpc-koopman report` on a study flown online: the usual report plus the latency section,
with the trials whose input age passes the study's threshold flagged and the aborted trials
counted."""

import json

from mpc_koopman.cli import main
from mpc_koopman.rollout import TrialRecord
from mpc_koopman.serve import SessionOptions
from mpc_koopman.study import StudyConfig, run_study
from tests.serve.helpers import TASK, make_study


def test_the_report_flags_the_trials_above_the_threshold(tmp_path):
    folder = tmp_path / "study"
    config = StudyConfig(participants=2, trials=1, observed=2, general=1, max_training=3)
    run_study(config, TASK, folder, progress=False)
    make_study(folder, 8000, count=2, config=config.to_dict(),
               session=SessionOptions(latency_ms=80.0))
    files = sorted((folder / "trials" / "P01").glob("*.npz"))
    slow, fast = files[0], files[1]
    for path, age in ((slow, 120.0), (fast, 20.0)):  # as the server files them
        rec = TrialRecord.load(path)
        rec.extra["latency"] = {"input_age_ms": [age] * rec.steps,
                                "rtt_ms": [None] + [10.0] * (rec.steps - 1)}
        rec.save(path)
    aborted = folder / "online" / "aborted" / "P02"
    aborted.mkdir(parents=True)
    (aborted / "training-none-000.1.npz").write_bytes(files[2].read_bytes())
    assert main(["report", str(folder)]) == 0
    latency = json.loads((folder / "results.json").read_text())["latency"]
    assert latency["threshold_ms"] == 80.0 and latency["n_trials"] == 2
    assert [(t["participant"], t["phase"], t["trial"]) for t in latency["flagged"]] == [
        ("P01", TrialRecord.load(slow).phase, TrialRecord.load(slow).trial)]
    assert latency["aborted"] == {"training": 1}
    text = (folder / "report.md").read_text()
    assert "## Latency (online study)" in text and "Flagged trials: 1." in text
    assert f"| P01 | {slow.stem} | 120.0 | 120.0 |" in text

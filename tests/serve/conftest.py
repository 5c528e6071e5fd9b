"""One model cache for the serve tests: the pilot's model is learned once per test process
(and by the server processes they start), never read from or written to the user's cache."""

import pytest


@pytest.fixture(scope="session", autouse=True)
def _model_cache(tmp_path_factory):
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("MPC_KOOPMAN_CACHE", str(tmp_path_factory.mktemp("model-cache")))
        yield

import os

import matplotlib

matplotlib.use("Agg")  # render_mode="human" must work headless in tests

try:
    from hypothesis import settings
except ImportError:  # hypothesis is in the test extra; without it tests/test_hypothesis.py fails to import
    pass
else:
    # ≥ 1,000 examples per strategy in CI (CI=true) or when scripts/test.sh asks for it;
    # 100 while developing. No deadline: the machine is shared and timings are noisy.
    settings.register_profile("ci", max_examples=1000, deadline=None, print_blob=True)
    settings.register_profile("dev", max_examples=100, deadline=None)
    default = "ci" if os.environ.get("CI") == "true" else "dev"
    settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", default))

"""The web page's tests: a real mosquitto (the service's tests' fixture) and a real headless Chromium."""

import pytest

from tests.gcs.service.conftest import broker  # noqa: F401 (a fixture)


@pytest.fixture
def browser(tmp_path):
    """Headless Chromium driven by selenium (Debian's ``chromium`` and ``chromium-driver``; .ci/run installs
    them when missing), 1200 x 800, as ``fm2gcs bench web`` starts it; quit afterwards."""
    from gcs.cli.bench_web import headless_chromium
    from gcs.errors import GcsError

    try:
        d = headless_chromium(tmp_path / "chromium-profile")
    except GcsError as e:
        pytest.fail(f"{e} (.ci/run installs it)")
    d.set_page_load_timeout(30)
    yield d
    d.quit()

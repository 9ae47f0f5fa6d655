"""``fm2gcs web``: the live page of one or more fleets, a client of the bus (see :mod:`gcs.web.server`)."""

from __future__ import annotations

import argparse

from gcs.errors import GcsError


def _listen(text: str) -> tuple[str, int]:
    host, _, port = text.rpartition(":")
    try:
        p = int(port)
    except ValueError:
        p = -1
    if not host or not 1 <= p <= 65535:
        raise argparse.ArgumentTypeError(f"expected HOST:PORT (a port from 1 to 65535), got {text!r}")
    return host.strip("[]"), p


def add_web(sub, make_parser, broker_login, in_file, float_in) -> None:
    """The ``web`` sub-command's options."""
    w = make_parser(sub, "web", "the fleets' live map in a browser, fed by the bus (no MAVLink)", cmd_web,
                    "fm2gcs web --fleet alpha --password-file web.pass            # http://127.0.0.1:8080/",
                    "fm2gcs web --fleet alpha --fleet bravo --listen 127.0.0.1:9000 --password-file web.pass "
                    "--broker-username viewer --broker-password-file viewer.pass")
    w.add_argument("--fleet", action="append", required=True, help="a fleet to show (repeatable)")
    w.add_argument("--listen", type=_listen, default=("127.0.0.1", 8080), metavar="HOST:PORT",
                   help="where the page is served (default 127.0.0.1:8080: loopback only)")
    w.add_argument("--password-file", required=True, type=in_file(4096, "password file"), metavar="FILE",
                   help="the page's password (a person logs in with it; never on the command line)")
    w.add_argument("--rate-hz", type=float_in(0.5, 20.0, "a rate in Hz"), default=5.0,
                   help="how often the page is sent the latest state")
    broker_login(w)


def cmd_web(a: argparse.Namespace) -> int:
    """``fm2gcs web``: serve the page until SIGTERM or Ctrl-C."""
    from pydantic import ValidationError

    from gcs.cli.serve_command import until_signal
    from gcs.files.input_file import read_text_file
    from gcs.service.config import FLEET_PATTERN, BrokerConfig
    from gcs.web.server import WebConfig, WebServer
    import re

    for f in a.fleet:
        if not re.match(FLEET_PATTERN, f):
            raise GcsError(f"--fleet {f[:80]!r}: a fleet's name is 1 to 64 letters, digits, '-' or '_'")
    password = read_text_file(a.password_file, "password file").strip()
    if len(password) < 8:
        raise GcsError(f"--password-file {a.password_file}: a password of at least 8 characters")
    fields = {"host": a.broker_host, "port": a.broker_port, "username": a.broker_username,
              "password_file": a.broker_password_file, "tls_ca_file": a.broker_tls_ca_file}
    try:
        broker = BrokerConfig(**{k: v for k, v in fields.items() if v is not None})
    except ValidationError as e:
        err = e.errors()[0]
        raise GcsError(f"--broker-{'-'.join(map(str, err['loc'])).replace('_', '-')}: "
                       f"{err['msg'].removeprefix('Value error, ')}") from None
    server = WebServer(WebConfig(tuple(dict.fromkeys(a.fleet)), a.listen[0], a.listen[1], broker, password, a.rate_hz))
    try:
        until_signal(server.run(), "web server")
    except OSError as e:
        raise GcsError(f"--listen {a.listen[0]}:{a.listen[1]}: {e.strerror or e}") from None
    return 0

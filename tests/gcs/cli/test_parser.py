"""The command line's parser: built for the sub-command a command line names, the same as the whole one."""

import subprocess
import sys

from gcs.cli.parser import COMMANDS, build_parser


def _choices(ap):
    return next(a for a in ap._actions if a.dest == "command").choices


def test_every_sub_command_is_built_alone_with_the_same_options_and_help():
    whole = _choices(build_parser())
    assert set(COMMANDS) == set(whole)
    for name in whole:
        alone = _choices(build_parser([name, "--help"]))
        assert name in alone
        assert alone[name].format_help() == whole[name].format_help(), name


def test_top_level_options_before_the_sub_command_and_an_unknown_one():
    assert set(_choices(build_parser(["-v", "-q", "sim"]))) == {"sim"}
    assert set(_choices(build_parser(["--version"]))) == set(COMMANDS)
    assert set(_choices(build_parser(["nosuch"]))) == set(COMMANDS)  # its error lists every command


def test_a_simulator_does_not_import_the_maps_to_parse_its_command_line():
    code = ("import sys; from gcs.cli.parser import build_parser; build_parser(['sim', '--vehicles', '2']);"
            "print(sorted(m for m in ('rasterio', 'scipy', 'shapely', 'gcs.maps.dem') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and out.stdout.strip() == "[]", out.stderr

"""Launch-file loading: validation, includes, substitution and error positions."""

from __future__ import annotations

import pytest

from conftest import ROOT, write_launch
from sojourn.core.launch import LaunchError, load_launch


def test_the_shipped_launch_files_are_valid():
    for path in sorted((ROOT / "launch").glob("*.yaml")):
        launch = load_launch(path)
        assert launch.spec.plugins, path


def test_syntax_error_names_file_and_line(tmp_path):
    f = write_launch(tmp_path, """
        name: x
        plugins:
          - name: a
            plugin: [unclosed
        """)
    with pytest.raises(LaunchError) as e:
        load_launch(f)
    assert f"{f}:4:" in str(e.value) or f"{f}:5:" in str(e.value)
    assert "YAML syntax error" in str(e.value)


def test_misspelt_field_names_line_and_field(tmp_path):
    f = write_launch(tmp_path, """
        name: x
        plugins:
          - name: scanner
            plugin: synthetic_scan
          - name: other
            plugin: synthetic_scan
            respwan: true
        """)
    with pytest.raises(LaunchError) as e:
        load_launch(f)
    assert f"{f}:7:5: plugins[1].respwan: Extra inputs are not permitted" in str(e.value)


def test_param_errors_point_at_the_param(tmp_path):
    f = write_launch(tmp_path, """
        name: x
        plugins:
          - name: scanner
            plugin: synthetic_scan
            params:
              rate_hz: -1
              beamz: 10
        """)
    with pytest.raises(LaunchError) as e:
        load_launch(f)
    text = str(e.value)
    assert f"{f}:6:7: plugins[0].params.rate_hz: Input should be greater than 0" in text
    assert f"{f}:7:7: plugins[0].params.beamz: Extra inputs are not permitted" in text


def test_unknown_plugin_lists_the_available_ones(tmp_path):
    f = write_launch(tmp_path, "plugins:\n  - {name: a, plugin: no_such_plugin}\n")
    with pytest.raises(LaunchError, match=r"launch.yaml:2:\d+: plugins\[0\].plugin: no plugin 'no_such_plugin'; available: .*synthetic_scan"):
        load_launch(f)


def test_unknown_remap_port_is_an_error(tmp_path):
    f = write_launch(tmp_path, "plugins:\n  - {name: a, plugin: scan_monitor, remap: {scna: lidar/scan}}\n")
    with pytest.raises(LaunchError, match=r"plugins\[0\].remap.scna: scan_monitor has no input or output 'scna'"):
        load_launch(f)


def test_duplicate_keys_and_names_are_errors(tmp_path):
    f = write_launch(tmp_path, "name: a\nname: b\n")
    with pytest.raises(LaunchError, match=r":2:1: name: duplicate key"):
        load_launch(f)
    f = write_launch(tmp_path, "plugins:\n  - {name: a, plugin: tf}\n  - {name: a, plugin: tf}\n")
    with pytest.raises(LaunchError, match="used twice"):
        load_launch(f)


def test_includes_args_and_substitution(tmp_path, monkeypatch):
    monkeypatch.setenv("SOJOURN_TEST_RATE", "7")
    write_launch(tmp_path, """
        args: {rate: 1, frame: laser}
        plugins:
          - name: scanner
            plugin: synthetic_scan
            params: {rate_hz: "${rate}", laser_frame: "${frame}_link", beams: "${env:SOJOURN_TEST_BEAMS:-90}"}
        """, "sensors.yaml")
    f = write_launch(tmp_path, """
        name: top
        namespace: rover/one
        args: {hz: 4}
        include:
          - file: sensors.yaml
            args: {rate: "${hz}"}
        plugins:
          - name: tf
            plugin: tf
            env: {RATE: "${env:SOJOURN_TEST_RATE}", DIR: "${dir}"}
        """)
    launch = load_launch(f)
    by_name = {p.name: p for p in launch.spec.plugins}
    assert by_name["scanner"].params == {"rate_hz": 4, "laser_frame": "laser_link", "beams": "90"}
    assert by_name["tf"].env == {"RATE": "7", "DIR": str(tmp_path)}
    assert launch.spec.namespace == "rover/one"
    assert "sensors.yaml" in launch.sources["scanner"]
    # --arg and --set override
    launch = load_launch(f, args={"hz": 9}, overrides=["scanner.beams=45"])
    assert by_name["scanner"].params["rate_hz"] == 4  # the earlier load is untouched
    scanner = next(p for p in launch.spec.plugins if p.name == "scanner")
    assert scanner.params["rate_hz"] == 9 and scanner.params["beams"] == 45


def test_errors_in_included_files_name_that_file(tmp_path):
    write_launch(tmp_path, "plugins:\n  - name: s\n    plugin: synthetic_scan\n    params: {rate_hz: 0}\n", "inc.yaml")
    f = write_launch(tmp_path, "plugins:\n  - {name: tf, plugin: tf}\ninclude:\n  - file: inc.yaml\n")
    with pytest.raises(LaunchError) as e:
        load_launch(f)
    assert "inc.yaml:4:" in str(e.value) and "params.rate_hz" in str(e.value)


def test_unknown_substitution_and_include_cycle(tmp_path):
    f = write_launch(tmp_path, "args: {a: 1}\nplugins:\n  - {name: x, plugin: tf, env: {A: '${b}'}}\n")
    with pytest.raises(LaunchError, match=r":3:\d+: plugins\[0\].env.A: unknown substitution \$\{b\}; args: a"):
        load_launch(f)
    write_launch(tmp_path, "include: [{file: b.yaml}]\n", "a.yaml")
    write_launch(tmp_path, "include: [{file: a.yaml}]\n", "b.yaml")
    with pytest.raises(LaunchError, match="include cycle"):
        load_launch(tmp_path / "a.yaml")


def test_bad_set_override(tmp_path):
    f = write_launch(tmp_path, "plugins:\n  - {name: tf, plugin: tf}\n")
    with pytest.raises(LaunchError, match="PLUGIN.PARAM=VALUE"):
        load_launch(f, overrides=["nobody.x=1"])
    with pytest.raises(LaunchError, match="cache_time_s"):
        load_launch(f, overrides=["tf.cache_time_s=-4"])

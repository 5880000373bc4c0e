"""Collector construction details that the training tests do not see."""
import multiprocessing.spawn as spawn
import sys

import pytest

pytest.importorskip("torchrl")

from navfusion.rl.collect import _main_module_hidden  # noqa: E402


def _main_entries():
    data = spawn.get_preparation_data("probe")
    return {k: data[k] for k in ("init_main_from_name", "init_main_from_path") if k in data}


def test_spawned_workers_do_not_import_the_main_module_while_hidden():
    main = sys.modules["__main__"]
    before = (main.__dict__.get("__spec__"), main.__dict__.get("__file__"))
    assert _main_entries(), "pytest's main module should be visible to spawn outside the context"
    with _main_module_hidden():
        assert _main_entries() == {}
    assert (main.__dict__.get("__spec__"), main.__dict__.get("__file__")) == before


def test_the_main_module_is_restored_after_an_error():
    main = sys.modules["__main__"]
    before = (main.__dict__.get("__spec__"), main.__dict__.get("__file__"))
    with pytest.raises(RuntimeError, match="boom"):
        with _main_module_hidden():
            raise RuntimeError("boom")
    assert (main.__dict__.get("__spec__"), main.__dict__.get("__file__")) == before


def test_traced_starts_print_and_restore_process_start(monkeypatch, capsys):
    import multiprocessing
    from multiprocessing import process

    from navfusion.rl.collect import _traced_process_starts

    original = process.BaseProcess.start
    monkeypatch.setenv("NAVFUSION_TRACE_STARTUP", "1")
    with _traced_process_starts():
        assert process.BaseProcess.start is not original
        p = multiprocessing.get_context("fork").Process(target=int)
        p.start()
        p.join()
    assert process.BaseProcess.start is original
    assert "started in" in capsys.readouterr().err
    monkeypatch.setenv("NAVFUSION_TRACE_STARTUP", "0")
    with _traced_process_starts():
        assert process.BaseProcess.start is original

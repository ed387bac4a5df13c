"""The GA's parameter table: named settings, the stored base, removed levers, docs and help."""

from __future__ import annotations

import json
import re
from dataclasses import asdict, fields, replace
from pathlib import Path

import numpy as np
import pytest

from monitorgp.config import ConfigError, to_dict
from monitorgp.evolve import (
    CALIBRATED,
    CONFIRMED,
    DEFAULT_GA,
    GA_SETTINGS,
    POLISHED,
    RACED,
    RACED_DUP,
    REMOVED_LEVERS,
    SETTING_NAMES,
    STORED_BASE,
    GAParams,
    GAState,
    initial_state,
    settings_markdown,
    stored_params,
    values_in_settings,
)
from monitorgp.evolve.params import TABLE
from monitorgp.evolve.scoring import Scorer
from monitorgp.experiment import experiment_from_definition, load_experiment
from monitorgp.sim import Condition

DOCS = Path(__file__).parent.parent / "docs"


def test_the_table_has_a_row_for_every_field_and_every_setting_is_its_column():
    assert [p.name for p in TABLE] == [f.name for f in fields(GAParams)]
    assert list(GA_SETTINGS) == list(SETTING_NAMES)
    for parameter in TABLE:
        assert len(parameter.values) == len(SETTING_NAMES), parameter.name
        for name in SETTING_NAMES:
            assert getattr(GA_SETTINGS[name], parameter.name) == parameter.value(name), (name, parameter.name)
    assert GAParams() == DEFAULT_GA == POLISHED == GA_SETTINGS["polished"] != GA_SETTINGS["confirmed"] == CONFIRMED
    assert CONFIRMED != GA_SETTINGS["raced-dup"] == RACED_DUP
    assert RACED_DUP != GA_SETTINGS["raced"] == RACED
    assert RACED != GA_SETTINGS["calibrated"] == CALIBRATED


def test_the_named_settings_differ_where_the_docs_say():
    differ = {name: {p.name for p in TABLE if p.value(name) != p.value("calibrated")} for name in SETTING_NAMES}
    assert differ["calibrated"] == set()
    assert differ["resampled"] == {"training_noise", "resample_interval", "final_selection_unseen"}
    assert differ["raced"] == {"race_pairs", "report_pairs"}
    assert differ["raced-dup"] == {"race_pairs", "report_pairs", "duplicate_weight"}
    assert differ["calibrated-v1"] == {"training_pairs", "training_tail_weight", "archive_share"}
    assert {"mutation_rate", "stagnation_limit", "training_pairs", "final_selection_pairs"} <= differ["paper-literal"]
    from_default = {p.name for p in TABLE if p.value("resampled-raced") != p.value("raced-dup")}
    assert from_default == {"training_noise", "resample_interval", "race_resampled", "race_doubling", "champion_cache",
                            "training_strata", "insertion_room", "pointer_ends", "transpose_weight", "unroll_weight",
                            "training_tail_weight", "training_tail_slope", "training_tail_join", "archive_share",
                            "archive_rescore", "final_selection_archive"}
    assert differ["confirmed"] - differ["resampled-raced"] == {"confirmation_pairs", "block_duplicate_weight"}
    assert {p.name for p in TABLE if p.value("confirmed") != p.value("resampled-raced")} == {
        "confirmation_pairs", "block_duplicate_weight"}
    assert {p.name for p in TABLE if p.value("polished") != p.value("confirmed")} == {
        "polish_pairs", "polish_steps", "polish_candidates"}


def test_the_docs_table_is_the_parameter_table():
    text = (DOCS / "evolution.md").read_text()
    assert settings_markdown() in text, "regenerate docs/evolution.md's table from evolve.settings_markdown()"
    # every field, each with a value in every named setting
    rows = [line for line in settings_markdown().splitlines()[2:]]
    assert len(rows) == len(TABLE) and all(line.count("|") == len(SETTING_NAMES) + 4 for line in rows)


#: What a stored definition without a field has meant since before the table existed: frozen, so
#: that what a stored run meant never follows a named setting's values.
STORED_BEFORE = {
    "population": 800, "genome_length": 30, "elite_fraction": 0.1, "reading_niche_fraction": 0.0,
    "tournament_size": 2, "mutation_rate": 1 / 500, "crossover_rate": 0.1, "rate_growth": 50.0,
    "max_mutation_rate": 1 / 30, "max_crossover_rate": 0.5, "stagnation_limit": 120, "max_generations": 1000,
    "training_pairs": 15, "test_pairs": 30, "training_noise": "fixed", "resample_interval": 1, "fitness_memory": False,
    "training_strata": False, "race_pairs": 0, "race_resampled": False, "race_doubling": False, "champion_cache": False,
    "replace_weight": 1.0, "operand_weight": 1.0, "pointer_weight": 1.0, "opcode_weight": 0.0,
    "insert_weight": 0.0, "delete_weight": 0.0, "duplicate_weight": 0.0, "transpose_weight": 0.0, "unroll_weight": 0.0,
    "block_duplicate_weight": 0.0,
    "insertion_room": "last", "pointer_ends": "wrap", "initial_nop_share": 1 / 11,
    "eva3_share": 0.25,
    "training_closeness_scale": None, "training_tail_weight": 0.0, "training_tail_slope": 0.0,
    "shaping_generations": 0, "training_tail_join": 2.0, "final_selection_pairs": 0, "final_selection_rounds": 1,
    "final_selection_unseen": False, "final_selection_archive": False, "report_pairs": 0, "archive_share": 0.0,
    "confirmation_pairs": 0, "polish_pairs": 0, "polish_steps": 0, "polish_candidates": 1, "polish_by_cell": False,
    "archive_rescore": False,
}


def test_the_stored_base_is_its_own_and_does_not_move():
    assert asdict(STORED_BASE) == STORED_BEFORE
    # a definition that lacks every added-later field reads back as the run it was
    definition = to_dict(replace(CALIBRATED, reading_niche_fraction=0.0, training_tail_weight=0.0, archive_share=0.0))
    assert "archive_share" not in definition
    assert stored_params(definition) == replace(CALIBRATED, reading_niche_fraction=0.0, training_tail_weight=0.0,
                                                archive_share=0.0)


@pytest.mark.parametrize("lever", sorted(REMOVED_LEVERS))
def test_a_removed_lever_at_its_neutral_value_is_read_and_any_other_value_refused(lever):
    definition = to_dict(CALIBRATED)
    assert stored_params({**definition, lever: REMOVED_LEVERS[lever]}) == CALIBRATED
    used = {"selection": "lexicase", "islands": 4, "migration_interval": 5, "migrants": 3,
            "shaping_patience": 30}[lever]
    with pytest.raises(ConfigError) as refused:
        stored_params({**definition, lever: used})
    message = str(refused.value)
    assert "\n" not in message and lever in message and "removed" in message


def _experiment_file(tmp_path, ga_line):
    path = tmp_path / "e.toml"
    path.write_text(f"[experiment]\nname = 'e'\nnoise = [0.2]\ndistances = ['2-10']\nseeds = 1\n[ga]\n{ga_line}\n")
    return path


def test_an_experiment_file_with_a_removed_lever_is_refused_unless_neutral(tmp_path):
    assert load_experiment(_experiment_file(tmp_path, "islands = 1")).ga == DEFAULT_GA
    with pytest.raises(ConfigError, match=r"e.toml \[ga\]: islands = 4 uses a lever that was removed"):
        load_experiment(_experiment_file(tmp_path, "islands = 4"))
    definition = load_experiment(_experiment_file(tmp_path, "population = 40")).definition()
    assert experiment_from_definition(definition).ga == replace(DEFAULT_GA, population=40)
    definition["ga"]["selection"] = "lexicase"  # a store written by a version that had lexicase
    with pytest.raises(ConfigError, match="stored \\[ga\\]: selection = 'lexicase'"):
        experiment_from_definition(definition)


def _header(data: bytes):
    size = int.from_bytes(data[:4], "little")
    return size, json.loads(data[4 : 4 + size])


def _with_header(data: bytes, header) -> bytes:
    size, _ = _header(data)
    head = json.dumps(header).encode()
    return len(head).to_bytes(4, "little") + head + data[4 + size :]


def test_a_checkpoint_of_a_removed_lever_is_read_only_at_its_neutral_value():
    state, _ = initial_state(Scorer(Condition(0.2, (2.0, 10.0)), 3, replace(CALIBRATED, population=20,
                                                                            training_pairs=5)))
    data = state.to_bytes()
    _, header = _header(data)
    header["scalars"]["shaping_ended"] = False  # as older checkpoints were written
    old = GAState.from_bytes(_with_header(data, header))
    assert np.array_equal(old.fitness, state.fitness) and old.generation == state.generation
    header["scalars"]["shaping_ended"] = True  # a run whose shaping ended: a removed lever was used
    with pytest.raises(ValueError, match="shaping_ended"):
        GAState.from_bytes(_with_header(data, header))
    header["scalars"]["shaping_ended"] = False
    header["arrays"]["case_scores"] = header["arrays"]["fitness"]  # a lexicase run's per-trial scores
    with pytest.raises(ValueError, match="case_scores"):
        GAState.from_bytes(_with_header(data, header))


def test_the_help_reads_its_values_from_the_table():
    from typer.testing import CliRunner

    from monitorgp.cli.common import app

    text = " ".join(CliRunner().invoke(app, ["evolve", "--help"], terminal_width=400).output.split())
    assert values_in_settings("stagnation_limit") == "300; 120 in paper-literal"
    for name in ("stagnation_limit", "population", "max_generations"):
        assert values_in_settings(name) in text
    for name in SETTING_NAMES:
        assert re.search(rf"\b{re.escape(name)}\b", text)


@pytest.mark.parametrize("bad", [dict(population=1), dict(mutation_rate=float("nan")), dict(rate_growth=0),
                                 dict(archive_share=1.5), dict(eva3_share=0.2), dict(resample_interval=0),
                                 dict(final_selection_unseen=1), dict(training_noise="sometimes"),
                                 dict(genome_length=0), dict(replace_weight=-1.0), dict(final_selection_rounds=0),
                                 dict(final_selection_rounds=11), dict(confirmation_pairs=1),
                                 dict(confirmation_pairs=-5)])
def test_each_bad_value_is_refused_in_one_line_naming_its_field(bad):
    (name,) = bad
    with pytest.raises(ValueError) as refused:
        GAParams(**bad)
    assert str(refused.value).startswith(f"{name} must be") and "\n" not in str(refused.value)


def test_a_store_whose_experiment_used_a_removed_lever_is_refused_in_one_line_and_left_alone(tmp_path, capsys):
    import hashlib
    import sqlite3

    from monitorgp.cli import run

    db = tmp_path / "old.db"
    path = _experiment_file(tmp_path, "population = 20\nmax_generations = 2\ntraining_pairs = 5")
    assert run(["experiment", str(path), "--db", str(db), "--workers", "1"]) == 0
    with sqlite3.connect(db) as conn:  # as a version with islands would have stored it
        definition = json.loads(conn.execute("SELECT definition FROM experiments").fetchone()[0])
        definition["ga"]["islands"] = 4
        conn.execute("UPDATE experiments SET definition = ?", (json.dumps(definition),))
    before = hashlib.sha256(db.read_bytes()).hexdigest()
    capsys.readouterr()
    for command in (["status"], ["report", "--out", str(tmp_path / "report")],
                    ["export", "--format", "csv", "--out", str(tmp_path / "tables")]):
        assert run([*command, "--db", str(db)]) == 2, command
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "islands = 4" in err and "removed" in err, (command, err)
    assert hashlib.sha256(db.read_bytes()).hexdigest() == before
    assert not (tmp_path / "tables").exists()

"""docs/reproduction.md is current: generated from reference/, the chapter suites' claims and
suites/campaign.toml by scripts/reproduction_ledger.py."""

from __future__ import annotations

import importlib.util
import tomllib
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent


def _ledger():
    spec = importlib.util.spec_from_file_location("reproduction_ledger",
                                                  REPO / "scripts" / "reproduction_ledger.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_committed_ledger_is_current():
    ledger = _ledger()
    text = ledger.ledger(REPO / "reference")
    assert (REPO / "docs" / "reproduction.md").read_text(encoding="utf-8") == text, \
        "docs/reproduction.md is not current: run python scripts/reproduction_ledger.py"
    for suite in ledger.SUITES:  # every claim of every chapter suite has its row
        claims = tomllib.loads((REPO / "suites" / f"{suite}.toml").read_text())["claim"]
        for claim in claims:
            assert f"| {claim['id']} |" in text


def test_every_queue_item_settles_claims_that_exist():
    ids = {c["id"] for suite in ("chapter3", "chapter4", "chapter5")
           for c in tomllib.loads((REPO / "suites" / f"{suite}.toml").read_text())["claim"]}
    queue = tomllib.loads((REPO / "suites" / "campaign.toml").read_text())["queue"]
    assert queue and all(set(item["settles"]) <= ids for item in queue)


def test_the_transport_sub_controllers_finding_is_in_the_ledger_with_the_commands_that_show_it():
    """Issue #31's must-hold: the transport sub-controller's cause, in the ledger, with its
    command; and the reference entry the finding measured is in reference/."""
    queue = tomllib.loads((REPO / "suites" / "campaign.toml").read_text())["queue"]
    item = next(i for i in queue if i["name"].startswith("key_to_door-transport-"))
    assert item.get("found") and "transport_signal" in item.get("shows", "")
    text = _ledger().ledger(REPO / "reference")
    assert "What was found: " + " ".join(item["found"].split()) in text
    assert item["shows"].strip() in text
    for entry in ("key_to_door-transport-pymunk-ppo-t52-s0",):
        assert entry in item["shows"] and (REPO / "reference" / entry / "archive.json").is_file()


def test_every_claim_not_reproduced_says_what_it_would_take():
    """Issue #31: every "not reproduced" (and "inconclusive") says what it was measured at and
    what would settle it: campaign.toml's [takes] has a text for each, and names only claims
    that exist."""
    ledger = _ledger()
    text = ledger.ledger(REPO / "reference")
    assert ledger.NOT_SAID not in text
    ids = {c["id"] for suite in ledger.SUITES
           for c in tomllib.loads((REPO / "suites" / f"{suite}.toml").read_text())["claim"]}
    takes = tomllib.loads((REPO / "suites" / "campaign.toml").read_text()).get("takes", {})
    assert set(takes) <= ids
    for row in text.splitlines():
        cells = [c.strip() for c in row.split("|")]
        if len(cells) > 9 and cells[1] in ids and cells[8] in ledger.UNSETTLED:
            assert f"- **{cells[1]}** ({cells[8]}:" in text and cells[1] in takes


def test_every_queue_command_names_options_that_exist():
    """Each `harness run` line of the queue resolves (tasks, algorithms and every --set): a
    command that would be refused on the next machine fails here first."""
    import shlex

    from harness import plugins
    from harness import run as runner

    registry = plugins.get()[1]
    queue = tomllib.loads((REPO / "suites" / "campaign.toml").read_text())["queue"]
    checked = 0
    for item in queue:
        for line in item["command"].replace("\\\n", " ").splitlines():
            argv = shlex.split(line.split("#")[0])
            if argv[:2] != ["harness", "run"]:
                continue
            kw, sets = {}, []
            for flag, value in zip(argv[2::2], argv[3::2]):
                if flag == "--set":
                    sets.append(value)
                elif flag in ("--steps", "--seed"):
                    kw[flag[2:]] = int(value)
                else:
                    assert flag in ("--task", "--algo", "--variant", "--backend"), (item["name"], flag)
                    kw[flag[2:]] = value
            runner.resolve(runner.RunSpec.from_sources(sets=sets, **kw), registry)
            checked += 1
    assert checked >= len(queue) - 1   # every item but the ones that only match or sweep

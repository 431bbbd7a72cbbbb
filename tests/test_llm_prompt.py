"""LLM norm: the pure parts (prompt builder, output parser, config, cache). No model, no network."""

import dataclasses
import inspect
import json
import math

import numpy as np
import pytest

from irmarl.games.config import ConfigError
from irmarl.ir.llm import prompt as P
from irmarl.ir.llm.cache import FILE_NAME, ResponseCache, cache_key
from irmarl.ir.llm.config import LLMConfig
from irmarl.ir.llm.parse import (ParseError, content_from_response, parse_generate, parse_robot_answer,
                              top_logprobs_from_response, yes_probability)


def _records(coop, episodes=1.0, game="snowdrift", events=None, returns=None, previous=None):
    coop = np.asarray(coop, float)
    events = events if events is not None else {"cleared": coop}
    prev = np.ones_like(coop) if previous is None else np.asarray(previous, float)
    return P.records_of(game, coop, events, returns, episodes, prev)


# --- prompt builder -------------------------------------------------------------------
def test_fmt_is_short():
    assert [P.fmt(x) for x in (3, 3.0, 0.25, 1 / 3, 2.5)] == ["3", "3", "0.25", "0.33", "2.5"]


def test_rules_name_the_payoffs_and_honour_extra():
    assert "gains 6 points" in P.game_rules("snowdrift", 4) and "pays 4" in P.game_rules("snowdrift", 4)
    text = P.game_rules("snowdrift", 3, {"benefit": 2.0, "cost": 5.0, "unrelated": 1})
    assert "3 robots" in text and "gains 2 points" in text and "pays 5" in text
    assert "stag" in P.game_rules("staghunt", 4).lower()
    with pytest.raises(ValueError):
        P.game_rules("chess", 4)


def test_norm_sentence_states_the_threshold_or_the_given_text():
    assert "at least 1 snow pile per episode" in P.norm_sentence("snowdrift", 1)
    assert "at least 2 stag hunts per episode" in P.norm_sentence("staghunt", 2)
    assert P.norm_sentence("snowdrift", 1, "help a good group.") == "Norm: help a good group."


def test_records_are_per_episode_and_keep_other_events():
    recs = _records([4, 0], episodes=2, game="staghunt",
                    events={"stags": np.array([4.0, 0.0]), "hares": np.array([0.0, 6.0])},
                    returns=np.array([20.0, 6.0]), previous=[1.0, 0.0])
    assert recs[0].acts == 2 and recs[1].acts == 0
    assert dict(recs[1].others) == {"hares": 3.0}
    assert recs[0].ret == 10 and recs[1].previous == 0
    line = P.robot_line("staghunt", recs[1])
    assert line == ("robot 1: joined 0 stag hunts per episode, caught 3 hares, earned 3 points; "
                    "reputation before: bad")
    assert _records([1, 2])[0].ret is None  # all-zero returns are not shown


def test_batch_summary_lists_every_robot():
    text = P.robot_lines("snowdrift", _records([3, 0, 1]), 1)
    assert text.splitlines()[0] == "Record of 1 episode (numbers per episode):"
    assert len(text.splitlines()) == 4 and "robot 2: cleared 1 snow pile per episode" in text


def test_example_values_follow_the_threshold_rule():
    for t in (1.0, 2.0, 0.5, 3.0):
        ex = P.example_values(t)
        assert all(good == (v >= t) for v, good in ex)
        assert {True, False} == {g for _, g in ex}
    assert all(g for _, g in P.example_values(0.0))


def test_yes_messages_shape():
    recs = _records([3, 0, 1, 2])
    msgs = P.yes_messages("snowdrift", recs, 1, 1, 1.0)
    assert msgs[0]["role"] == "system" and "Norm:" in msgs[0]["content"] and "Snowdrift" in msgs[0]["content"]
    assert msgs[-1] == {"role": "user", "content": "Robot cleared 0 piles. Good?"}
    shots = msgs[1:-1]
    assert len(shots) == 2 * len(P.example_values(1.0))
    assert [m["content"] for m in shots[1::2]] == ["yes" if g else "no" for _, g in P.example_values(1.0)]
    # the robots of a batch share everything but the last turn (llama.cpp prompt cache)
    other = P.yes_messages("snowdrift", recs, 0, 1, 1.0)
    assert other[:-1] == msgs[:-1] and other[-1] != msgs[-1]
    # batch context puts every robot's line in the system turn; no examples with a custom norm text
    ctx = P.yes_messages("snowdrift", _records([12, 0, 4, 2], episodes=4), 1, 4, 1.0, batch_context=True)
    assert "robot 3: cleared 0.5 snow piles per episode" in ctx[0]["content"]
    assert ctx[-1]["content"] == "Robot cleared 0 piles per episode. Good?"
    assert len(P.yes_messages("snowdrift", recs, 1, 1, 1.0, norm_text="be nice.")) == 2


def test_generate_robot_messages_mirror_the_yes_turns():
    recs = _records([3, 0, 1, 2])
    msgs = P.generate_robot_messages("snowdrift", recs, 1, 1, 1.0)
    yes = P.yes_messages("snowdrift", recs, 1, 1, 1.0)
    assert [m["content"] for m in msgs[1::2]] == [m["content"] for m in yes[1::2]]  # same questions
    assert "JSON" in msgs[0]["content"] and msgs[-1]["content"] == "Robot cleared 0 piles. Good?"
    answers = [json.loads(m["content"]) for m in msgs[2:-1:2]]
    assert list(answers[0]) == ["reason", "good"]  # reason first, then the verdict
    assert answers[1] == {"reason": "cleared 0, fewer than 1", "good": False}
    for m, (v, good) in zip(msgs[2:-1:2], P.example_values(1.0)):
        assert parse_robot_answer(m["content"]) == (float(good), P.example_reason("snowdrift", v, 1.0))
    cont = json.loads(P.generate_robot_messages("snowdrift", recs, 1, 1, 2.0, binary=False)[4]["content"])
    assert cont == {"reason": "cleared 0, fewer than 2", "score": 0.0}
    schema = P.robot_answer_schema(True, 40)
    assert schema["required"] == ["reason", "good"] and schema["properties"]["reason"]["maxLength"] == 40
    assert P.robot_answer_schema(False)["properties"]["score"] == {"type": "number", "minimum": 0, "maximum": 1}


def test_parse_robot_answer():
    assert parse_robot_answer('{"reason": "x", "good": true}') == (1.0, "x")
    assert parse_robot_answer('{"score": 0.4}', binary=False) == (0.4, "")
    for bad in ('{"reason": "x"}', '{"good": 3}', "yes", '{"score": -0.1}'):
        with pytest.raises(ParseError):
            parse_robot_answer(bad)
    with pytest.raises(ParseError):
        parse_robot_answer('{"good": true}', binary=False)


def test_generate_messages_and_schema():
    recs = _records([3, 0, 1])
    msgs = P.generate_messages("snowdrift", recs, 1, 1.0)
    assert "JSON" in msgs[0]["content"] and msgs[-1]["content"].endswith("Judge every robot.")
    example = json.loads(msgs[2]["content"])  # the worked example answer parses with our own parser
    scores, _ = parse_generate(msgs[2]["content"], 3)
    assert scores == [1.0, 0.0, 1.0] and len(example["robots"]) == 3
    schema = P.generate_schema(3, binary=True, reason_chars=50)
    items = schema["properties"]["robots"]["prefixItems"]
    assert [it["properties"]["robot"]["const"] for it in items] == [0, 1, 2]
    assert items[0]["properties"]["good"] == {"type": "boolean"}
    assert items[0]["properties"]["reason"]["maxLength"] == 50
    cont = P.generate_schema(2, binary=False)["properties"]["robots"]["prefixItems"][1]["properties"]["score"]
    assert cont == {"type": "number", "minimum": 0, "maximum": 1}
    json.dumps(schema)


def test_prompt_is_deterministic():
    a = P.generate_messages("snowdrift", _records([2, 1]), 1, 1.0)
    b = P.generate_messages("snowdrift", _records([2, 1]), 1, 1.0)
    assert a == b


# --- output parser --------------------------------------------------------------------
def test_parse_generate_valid_any_order_and_fenced():
    text = ('```json\n{"robots": [{"robot": 1, "reason": "none", "good": false}, '
            '{"robot": 0, "reason": "x", "good": true}]}\n```')
    assert parse_generate(text, 2) == ([1.0, 0.0], ["x", "none"])
    assert parse_generate('sure: {"robots": [{"robot": "0", "score": 0.25}]} ok', 1, binary=True)[0] == [0.25]
    assert parse_generate('{"robots": [{"robot": 0, "good": "yes", "reason": "' + "r" * 99 + '"}]}',
                          1, reason_chars=10) == ([1.0], ["r" * 10])


@pytest.mark.parametrize("text,why", [
    ("", "empty"), ("no json here", "not JSON"), ("[1, 2]", "object"), ('{"robots": 3}', "list"),
    ('{"robots": [{"robot": 0, "good": true}]}', "missing: [1]"),
    ('{"robots": [{"robot": 0, "good": true}, {"robot": 0, "good": false}]}', "twice"),
    ('{"robots": [{"robot": 0, "good": true}, {"robot": 2, "good": false}]}', "id in"),
    ('{"robots": [{"robot": 0, "good": 1}, {"robot": 1, "good": false}]}', "true/false"),
    ('{"robots": [{"robot": 0, "score": 1.5}, {"robot": 1, "score": 0}]}', "in [0, 1]"),
    ('{"robots": [{"robot": 0, "score": NaN}, {"robot": 1, "score": 0}]}', "number"),
    ('{"robots": [{"robot": 0}, {"robot": 1, "good": true}]}', "missing verdict"),
    ('{"robots": [{"robot": true, "good": true}, {"robot": 1, "good": true}]}', "id in"),
    ('{"robots": ["a", {"robot": 1, "good": true}]}', "not an object"),
])
def test_parse_generate_rejects(text, why):
    with pytest.raises(ParseError, match=why.replace("[", r"\[").replace("]", r"\]")):
        parse_generate(text, 2)


def test_parse_generate_non_binary_needs_a_score():
    with pytest.raises(ParseError):
        parse_generate('{"robots": [{"robot": 0, "good": true}]}', 1, binary=False)
    assert parse_generate('{"robots": [{"robot": 0, "score": 0.7}]}', 1, binary=False)[0] == [0.7]


def test_yes_probability():
    lp = math.log
    assert yes_probability([("Yes", lp(0.6)), (" no", lp(0.2)), ("The", lp(0.1))]) == pytest.approx(0.75)
    assert yes_probability([("yes", lp(0.3)), ("YES.", lp(0.3)), ("No", lp(0.2))]) == pytest.approx(0.75)
    assert yes_probability([("no", 0.0)]) == 0.0
    assert yes_probability([("no", lp(0.5)), ("x", float("-inf"))]) == 0.0
    for bad in ([], [("The", lp(0.9))], [("yes",)], [(1, 0.0)], [("yes", "0")], None):
        with pytest.raises(ParseError):
            yes_probability(bad)


def test_response_extractors():
    resp = {"choices": [{"message": {"content": "hi"},
                         "logprobs": {"content": [{"token": "Yes", "logprob": -0.1,
                                                   "top_logprobs": [{"token": "Yes", "logprob": -0.1},
                                                                    {"token": "No", "logprob": -2.0}]}]}}]}
    assert content_from_response(resp) == "hi"
    assert top_logprobs_from_response(resp) == [("Yes", -0.1), ("No", -2.0)]
    for bad in ({}, {"choices": []}, {"choices": [{"message": {"content": None}}]}, {"choices": [{}]}):
        with pytest.raises(ParseError):
            content_from_response(bad)
        with pytest.raises(ParseError):
            top_logprobs_from_response(bad)


# --- config -----------------------------------------------------------------------------
def test_config_defaults_validate_and_docstrings():
    cfg = LLMConfig()
    cfg.validate()
    assert cfg.backend == "embedded" and cfg.scoring in ("generate", "yes_probability")
    src = inspect.getsource(inspect.getmodule(LLMConfig))
    for f in dataclasses.fields(LLMConfig):  # every field has a docstring right below it
        assert f'    {f.name}: ' in src
        after = src.split(f"    {f.name}: ", 1)[1].splitlines()[1].strip()
        assert after.startswith('"""'), f.name


@pytest.mark.parametrize("changes,field", [
    ({"backend": "gpu"}, "backend"), ({"scoring": "vote"}, "scoring"),
    ({"backend": "openai", "base_url": "ftp://x", "model": "m"}, "base_url"),
    ({"backend": "openai", "base_url": "http://127.0.0.1:1/v1"}, "model"),
    ({"api_key_env": "sk-abc-123"}, "api_key_env"), ({"timeout_s": 0}, "timeout_s"),
    ({"timeout_s": float("nan")}, "timeout_s"), ({"max_retries": -1}, "max_retries"),
    ({"max_retries": 1.5}, "max_retries"), ({"backoff_s": -1}, "backoff_s"), ({"threshold": 1.2}, "threshold"),
    ({"binary": 1}, "binary"), ({"every_k_episodes": -2}, "every_k_episodes"), ({"threads": 0}, "threads"),
    ({"cache_dir": 3}, "cache_dir"), ({"examples": "yes"}, "examples"), ({"context": 10}, "context"),
])
def test_config_errors_name_the_field(changes, field):
    with pytest.raises(ConfigError) as e:
        LLMConfig(**changes)
    assert e.value.field == field and str(e.value).startswith(field + ":")


def test_openai_config_ok():
    cfg = LLMConfig(backend="openai", base_url="http://127.0.0.1:8080/v1", model="m", api_key_env="MY_KEY")
    assert cfg.replace(timeout_s=3).timeout_s == 3


# --- cache ------------------------------------------------------------------------------
def test_cache_persists_and_survives_a_torn_line(tmp_path):
    k1, k2 = cache_key("m", {"messages": [1]}), cache_key("m", {"messages": [2]})
    assert k1 != k2 and k1 == cache_key("m", {"messages": [1]}) and k1 != cache_key("other", {"messages": [1]})
    c = ResponseCache(str(tmp_path))
    c.put(k1, [["yes", -0.1]])
    c.close()
    with open(tmp_path / FILE_NAME, "a") as f:
        f.write('{"key": "torn", "val')  # a crash mid-write
    c = ResponseCache(str(tmp_path))
    assert c.get(k1) == [["yes", -0.1]] and c.skipped_lines == 1
    c.put(k2, "text")
    c.close()
    c = ResponseCache(str(tmp_path))
    assert c.get(k2) == "text" and len(c) == 2
    assert ResponseCache("").get(k1) is None

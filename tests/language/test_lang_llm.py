"""The llm parser against a local fake OpenAI-compatible server (127.0.0.1 only)."""

from __future__ import annotations

import json
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any

import pytest

from dream2real.cli import main
from dream2real.errors import UserError
from dream2real.language import GroundingError, objects_from_data, parse_instruction

OBJS = objects_from_data([
    {"id": 1, "name": "apple", "description": "an apple"},
    {"id": 2, "name": "bowl", "description": "a blue and white bowl"},
    {"id": 3, "name": "mug", "description": "a white mug"},
    {"id": 4, "name": "red ball", "description": "a red ball"},
    {"id": 5, "name": "black ball", "description": "a black ball"},
])
GOOD = {"movable_id": 1, "relevant_ids": [2], "relation": {"type": "inside", "reference_ids": [2]},
        "goal_caption": "an apple inside a blue and white bowl",
        "normalising_caption": "an apple and a blue and white bowl", "confidence": 0.9, "problem": None}


class FakeLLM:
    """Answers /v1/chat/completions from a script of (status, content or body, delay) steps."""

    def __init__(self) -> None:
        self.script: list[tuple[int, Any, float]] = []
        self.requests: list[dict[str, Any]] = []
        self.headers: list[dict[str, str]] = []
        fake = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *args: Any) -> None:  # keep test output quiet
                pass

            def do_POST(self) -> None:  # noqa: N802 (http.server's naming)
                body = json.loads(self.rfile.read(int(self.headers["Content-Length"])))
                fake.requests.append(body)
                fake.headers.append(dict(self.headers))
                if self.path != "/v1/chat/completions":
                    self._send(404, {"error": {"message": "not found"}})
                    return
                status, payload, delay = fake.script.pop(0) if len(fake.script) > 1 else fake.script[0]
                time.sleep(delay)
                if status == 200 and not isinstance(payload, bytes):  # the answer; bytes are a raw body
                    content = payload if isinstance(payload, str) else json.dumps(payload)
                    payload = {"id": "x", "object": "chat.completion", "model": body.get("model"),
                               "choices": [{"index": 0, "finish_reason": "stop",
                                            "message": {"role": "assistant", "content": content}}]}
                self._send(status, payload)

            def _send(self, status: int, payload: Any) -> None:
                data = payload if isinstance(payload, bytes) else json.dumps(payload).encode()
                try:
                    self.send_response(status)
                    self.send_header("Content-Type", "application/json")
                    self.send_header("Content-Length", str(len(data)))
                    self.end_headers()
                    self.wfile.write(data)
                except (BrokenPipeError, ConnectionResetError):
                    pass  # the client timed out and left

        self.server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.server.daemon_threads = True
        self.thread = threading.Thread(target=self.server.serve_forever, kwargs={"poll_interval": 0.02}, daemon=True)
        self.thread.start()

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.server.server_address[1]}/v1"

    def then(self, status: int, payload: Any, delay: float = 0.0) -> FakeLLM:
        self.script.append((status, payload, delay))
        return self

    def close(self) -> None:
        self.server.shutdown()
        self.server.server_close()


@pytest.fixture
def fake():
    f = FakeLLM()
    yield f
    f.close()


@pytest.fixture
def cfg(fake, tmp_path, monkeypatch):
    monkeypatch.delenv("OPENAI_API_KEY", raising=False)
    return {"base_url": fake.url, "model": "test-model", "cache_dir": str(tmp_path / "cache"),
            "backoff_s": 0.01, "retries": 2, "timeout_s": 5.0}


def llm(text: str, **cfg):
    return parse_instruction(text, OBJS, parser="llm", **cfg)


def test_answer_becomes_taskspec_and_request_is_openai_shaped(fake, cfg, monkeypatch):
    monkeypatch.setenv("OPENAI_API_KEY", "sk-test")
    fake.then(200, GOOD)
    spec = llm("put the apple in the bowl", **cfg)
    d = spec.to_dict()
    assert (d["movable"], d["relevant"], d["relation"]["type"]) == ("apple", ["bowl"], "inside")
    assert d["distractors"] == ["mug", "red ball", "black ball"]
    assert d["goal_caption"] == GOOD["goal_caption"] and d["parser"] == "llm" and d["confidence"] == 0.9
    req = fake.requests[0]
    assert req["model"] == "test-model" and req["temperature"] == 0
    assert req["response_format"]["type"] == "json_schema"
    schema = req["response_format"]["json_schema"]["schema"]
    assert set(schema["required"]) >= {"movable_id", "relevant_ids", "relation", "goal_caption"}
    user = req["messages"][-1]["content"]
    assert "put the apple in the bowl" in user and "id 2: bowl (a blue and white bowl)" in user
    assert fake.headers[0]["Authorization"] == "Bearer sk-test"


def test_cache_is_keyed_by_prompt_and_model(fake, cfg, tmp_path):
    fake.then(200, GOOD)
    llm("put the apple in the bowl", **cfg)
    llm("put the apple in the bowl", **cfg)
    assert len(fake.requests) == 1
    assert len(list((tmp_path / "cache").glob("*.json"))) == 1
    llm("put the apple in the bowl", **{**cfg, "model": "other-model"})
    llm("put the apple into the bowl", **cfg)
    assert len(fake.requests) == 3
    llm("put the apple in the bowl", **{**cfg, "use_cache": False})
    assert len(fake.requests) == 4


def test_malformed_answer_is_retried(fake, cfg):
    fake.then(200, "{this is not json").then(200, GOOD)
    assert llm("put the apple in the bowl", **cfg).movable == 1
    assert len(fake.requests) == 2


def test_always_malformed_gives_up_with_reason(fake, cfg, tmp_path):
    fake.then(200, "Sure! The apple goes in the bowl.")
    with pytest.raises(UserError, match="not valid JSON") as e:
        llm("put the apple in the bowl", **cfg)
    assert "3 tries" in str(e.value) and len(fake.requests) == 3
    assert not list((tmp_path / "cache").glob("*.json"))  # a bad answer is never cached


@pytest.mark.parametrize("bad, needle", [
    ({**GOOD, "movable_id": 42}, "not in the scene"),
    ({**GOOD, "relation": {"type": "levitate", "reference_ids": [2]}}, "levitate"),
    ({"choices": []}, "choices"),
    ([1, 2, 3], "not a JSON object"),
])
def test_invalid_answers_are_rejected(fake, cfg, bad, needle):
    if isinstance(bad, dict) and "choices" in bad:
        fake.then(200, json.dumps(bad).encode())
    else:
        fake.then(200, json.dumps(bad))
    with pytest.raises(UserError, match=needle):
        llm("put the apple in the bowl", **cfg)


def test_server_error_then_success(fake, cfg):
    fake.then(500, {"error": {"message": "overloaded"}}).then(429, {"error": "slow down"}).then(200, GOOD)
    assert llm("put the apple in the bowl", **cfg).relevant == [2]
    assert len(fake.requests) == 3


def test_timeout_is_retried_then_reported(fake, cfg):
    fake.then(200, GOOD, delay=1.0)
    t0 = time.perf_counter()
    with pytest.raises(UserError, match="no answer within 0.2 s"):
        llm("put the apple in the bowl", **{**cfg, "timeout_s": 0.2, "retries": 1})
    assert time.perf_counter() - t0 < 3.0 and len(fake.requests) == 2


def test_timeout_then_success(fake, cfg):
    fake.then(200, GOOD, delay=1.0).then(200, GOOD)
    assert llm("put the apple in the bowl", **{**cfg, "timeout_s": 0.3}).movable == 1


def test_model_reports_a_problem_as_grounding_error(fake, cfg):
    fake.then(200, {**GOOD, "movable_id": None, "relevant_ids": [], "relation": None,
                    "problem": "There is no pear in the scene."})
    with pytest.raises(GroundingError, match="no pear in the scene; objects: apple, bowl, mug"):
        llm("put the pear in the bowl", **cfg)


def test_auth_error_is_not_retried(fake, cfg):
    fake.then(401, {"error": {"message": "bad key"}})
    with pytest.raises(UserError, match="OPENAI_API_KEY"):
        llm("put the apple in the bowl", **cfg)
    assert len(fake.requests) == 1


def test_server_without_json_schema_falls_back_to_json_object(fake, cfg):
    fake.then(400, {"error": {"message": "response_format json_schema is not supported"}}).then(200, GOOD)
    assert llm("put the apple in the bowl", **cfg).movable == 1
    assert fake.requests[1]["response_format"] == {"type": "json_object"}


def test_other_client_errors_stop(fake, cfg):
    fake.then(400, {"error": {"message": "context too long"}})
    with pytest.raises(UserError, match="HTTP 400"):
        llm("put the apple in the bowl", **cfg)
    assert len(fake.requests) == 1


def test_fenced_json_names_and_patterns(fake, cfg):
    answer = {"movable_id": "black ball", "relevant_ids": ["red ball"],
              "relation": {"type": "triangle", "reference_ids": [4]}, "goal_caption": "",
              "normalising_caption": "", "confidence": 1, "problem": None}
    fake.then(200, "```json\n" + json.dumps(answer) + "\n```")
    spec = llm("complete the triangle with the black ball", **cfg)
    assert (spec.movable, spec.relevant, spec.relation.type, spec.relation.references) == (5, [4], "triangle", [4])
    assert spec.goal_caption == "two balls arranged in a triangle"  # generated when the model leaves it empty


def test_endpoint_and_model_from_environment(fake, cfg, monkeypatch):
    monkeypatch.setenv("DREAM2REAL_LLM_BASE_URL", fake.url)
    monkeypatch.setenv("DREAM2REAL_LLM_MODEL", "env-model")
    fake.then(200, GOOD)
    llm("put the apple in the bowl", cache_dir=cfg["cache_dir"])
    assert fake.requests[0]["model"] == "env-model"


def test_missing_configuration(monkeypatch, tmp_path):
    monkeypatch.delenv("DREAM2REAL_LLM_BASE_URL", raising=False)
    monkeypatch.delenv("DREAM2REAL_LLM_MODEL", raising=False)
    with pytest.raises(UserError, match="DREAM2REAL_LLM_BASE_URL"):
        llm("put the apple in the bowl", cache_dir=str(tmp_path))
    with pytest.raises(UserError, match="DREAM2REAL_LLM_MODEL"):
        llm("put the apple in the bowl", base_url="http://127.0.0.1:9/v1", cache_dir=str(tmp_path))
    with pytest.raises(UserError, match="unknown llm-parser option"):
        llm("put the apple in the bowl", temperature=0.7)


def test_unreachable_server(cfg):
    closed = FakeLLM()
    url = closed.url
    closed.close()
    with pytest.raises(UserError, match="cannot reach"):
        llm("put the apple in the bowl", **{**cfg, "base_url": url, "retries": 1})


def test_cli_with_llm(fake, cfg, tmp_path, capsys):
    (tmp_path / "scan" / "scene_model").mkdir(parents=True)
    (tmp_path / "scan" / "scene_model" / "objects.json").write_text(json.dumps([o.to_dict() for o in OBJS]))
    fake.then(200, GOOD)
    rc = main(["parse", str(tmp_path / "scan"), "put the apple in the bowl", "--parser", "llm",
               "--llm-base-url", fake.url, "--llm-model", "m", "--no-cache"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert out["movable"] == "apple" and out["parser"] == "llm"


def test_relation_references_are_kept_apart_from_relevant(fake, cfg):
    answer = {**GOOD, "movable_id": 5, "relevant_ids": [4, 3],
              "relation": {"type": "triangle", "reference_ids": [4]}, "goal_caption": "balls in a triangle",
              "normalising_caption": "balls"}
    fake.then(200, answer)
    spec = llm("complete the triangle with the black ball", **cfg)
    assert spec.relevant == [3, 4] and spec.relation.references == [4]
    assert spec.goal_caption == "balls in a triangle"


def test_free_text_completion_for_other_stages(fake, cfg):
    from dream2real.language.llm import LLMClient, LLMConfig, complete

    fake.then(500, {"error": "busy"}).then(200, "  A red apple, seen from above.  ")
    assert complete("merge these captions: ...", system="be brief", **cfg) == "A red apple, seen from above."
    body = fake.requests[-1]
    assert "response_format" not in body and body["messages"][0] == {"role": "system", "content": "be brief"}
    assert LLMClient(LLMConfig.make(**cfg)).complete("merge these captions: ...", system="be brief") \
        == "A red apple, seen from above."  # from the cache
    assert len(fake.requests) == 2

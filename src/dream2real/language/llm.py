"""The ``llm`` instruction parser: any OpenAI-compatible chat endpoint.

Hosted APIs and local servers (llama.cpp, Ollama, vLLM) all speak
``POST {base_url}/chat/completions``. The reply is constrained by a JSON
schema, sampled at temperature 0, checked against the scene (unknown ids are a
malformed answer and are retried), and cached on disk keyed by the model and
the full prompt, so reruns cost nothing and are reproducible.

Standard library only (urllib): no client package to install.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import time
import urllib.error
import urllib.request
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

from dream2real.errors import UserError
from dream2real.language.build import build_taskspec
from dream2real.language.config import LLMConfig
from dream2real.language.errors import GroundingError, scene_list
from dream2real.language.objects import ObjectInfo
from dream2real.language.taskspec import RELATION_TYPES, TaskSpec

T = TypeVar("T")


SYSTEM_PROMPT = (
    "You interpret instructions for a robot that rearranges objects on a table. You are given the objects "
    "in the scene (id, name, description) and the user's instruction. Decide:\n"
    "- movable_id: the id of the one object the robot should move;\n"
    "- relevant_ids: ids of the other objects the goal refers to (containers, reference objects, the other "
    "members of a pattern such as the other bottles of a row); every other object is a distractor;\n"
    "- relation: {type, reference_ids}, type one of " + ", ".join(RELATION_TYPES) + " (row, triangle and "
    "x_shape mean the movable completes that pattern with the reference objects);\n"
    "- goal_caption: a short image caption of the scene once the instruction is done, built from the "
    'objects\' descriptions, e.g. "an apple inside a blue and white bowl";\n'
    '- normalising_caption: the same objects without the spatial relation, e.g. "an apple and a blue and '
    'white bowl";\n'
    "- confidence: 0 to 1;\n"
    "- problem: null, or one sentence saying why the instruction cannot be grounded (it names an object "
    "that is not in the scene, it fits two objects equally well, or it names nothing to move); then "
    "movable_id is null.\n"
    "Use only ids from the list. Reply with the JSON object only."
)

SCHEMA: dict[str, Any] = {
    "type": "object",
    "additionalProperties": False,
    "required": ["movable_id", "relevant_ids", "relation", "goal_caption", "normalising_caption",
                 "confidence", "problem"],
    "properties": {
        "movable_id": {"type": ["integer", "null"]},
        "relevant_ids": {"type": "array", "items": {"type": "integer"}},
        "relation": {
            "anyOf": [
                {"type": "null"},
                {"type": "object", "additionalProperties": False, "required": ["type", "reference_ids"],
                 "properties": {"type": {"type": "string", "enum": list(RELATION_TYPES)},
                                "reference_ids": {"type": "array", "items": {"type": "integer"}}}},
            ]
        },
        "goal_caption": {"type": "string"},
        "normalising_caption": {"type": "string"},
        "confidence": {"type": "number"},
        "problem": {"type": ["string", "null"]},
    },
}


def build_messages(instruction: str, objects: list[ObjectInfo]) -> list[dict[str, str]]:
    lines = [f"- id {o.id}: {o.name} ({o.description})" for o in objects]
    user = "Objects in the scene:\n" + "\n".join(lines) + f"\n\nInstruction: {instruction.strip()}"
    return [{"role": "system", "content": SYSTEM_PROMPT}, {"role": "user", "content": user}]


class _Retry(Exception):
    """A failure worth another try (timeout, 429/5xx, malformed answer)."""


class LLMClient:
    """Chat completions with retries, backoff and an on-disk cache; shared by the parser and other stages.

    ``LLMClient().complete(prompt)`` gives one free-text answer (temperature 0),
    configured from the environment like the parser.
    """

    def __init__(self, config: LLMConfig | None = None) -> None:
        self.config = config or LLMConfig.make()

    # --- transport -------------------------------------------------------------

    def _url(self) -> str:
        base = (self.config.base_url or "").rstrip("/")
        return base if base.endswith("/chat/completions") else base + "/chat/completions"

    def _body(self, messages: list[dict[str, str]], response_format: str,
              schema: dict[str, Any] | None) -> dict[str, Any]:
        body: dict[str, Any] = {"model": self.config.model, "messages": messages, "temperature": 0,
                                "max_tokens": self.config.max_tokens}
        if schema is None:
            return body  # free text
        if response_format == "json_schema":
            body["response_format"] = {"type": "json_schema",
                                       "json_schema": {"name": "taskspec", "strict": True, "schema": schema}}
        elif response_format == "json_object":
            body["response_format"] = {"type": "json_object"}
        return body

    def _post(self, body: dict[str, Any]) -> dict[str, Any]:
        headers = {"Content-Type": "application/json", "Accept": "application/json"}
        key = os.environ.get(self.config.api_key_env, "")
        if key:
            headers["Authorization"] = f"Bearer {key}"
        req = urllib.request.Request(self._url(), data=json.dumps(body).encode(), headers=headers, method="POST")
        try:
            with urllib.request.urlopen(req, timeout=self.config.timeout_s) as resp:
                raw = resp.read()
        except urllib.error.HTTPError as exc:
            text = exc.read().decode("utf-8", "replace")[:300].replace("\n", " ")
            if exc.code == 429 or exc.code >= 500:
                raise _Retry(f"HTTP {exc.code} {text}".strip()) from None
            if exc.code in (401, 403):
                raise UserError(f"the language model at {self._url()} refused the request (HTTP {exc.code}); "
                                f"check the API key in ${self.config.api_key_env}") from None
            raise _HTTPClientError(exc.code, text) from None
        except TimeoutError:
            raise _Retry(f"no answer within {self.config.timeout_s:g} s") from None
        except urllib.error.URLError as exc:
            reason = exc.reason
            if isinstance(reason, TimeoutError):
                raise _Retry(f"no answer within {self.config.timeout_s:g} s") from None
            raise _Retry(f"cannot reach it ({reason})") from None
        except (ConnectionError, OSError) as exc:
            raise _Retry(f"connection failed ({exc})") from None
        try:
            return json.loads(raw)
        except (json.JSONDecodeError, UnicodeDecodeError):
            raise _Retry("the response body is not JSON") from None

    # --- cache -----------------------------------------------------------------

    def cache_key(self, messages: list[dict[str, str]], schema: dict[str, Any] | None = SCHEMA) -> str:
        blob = json.dumps({"model": self.config.model, "messages": messages, "schema": schema,
                           "temperature": 0}, sort_keys=True)
        return hashlib.sha256(blob.encode()).hexdigest()

    def _cache_path(self, key: str) -> Path | None:
        if not self.config.use_cache or not self.config.cache_dir:
            return None
        return Path(self.config.cache_dir).expanduser() / f"{key}.json"

    def _cache_get(self, key: str) -> str | None:
        path = self._cache_path(key)
        if path is None or not path.is_file():
            return None
        try:
            return str(json.loads(path.read_text())["content"])
        except (OSError, ValueError, KeyError, TypeError):
            return None  # a damaged entry is just a miss

    def _cache_put(self, key: str, content: str) -> None:
        path = self._cache_path(key)
        if path is None:
            return
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
            tmp.write_text(json.dumps({"model": self.config.model, "content": content}) + "\n")
            os.replace(tmp, path)  # atomic: a reader never sees half an entry
        except OSError:
            pass  # caching is an optimisation; a read-only cache folder must not fail the parse

    # --- the answer --------------------------------------------------------------

    @staticmethod
    def _content(response: dict[str, Any]) -> str:
        try:
            content = response["choices"][0]["message"]["content"]
        except (KeyError, IndexError, TypeError):
            raise _Retry("the response has no choices[0].message.content") from None
        if not isinstance(content, str) or not content.strip():
            raise _Retry("the answer is empty")
        return content

    def chat(self, messages: list[dict[str, str]], accept: Callable[[str], T],
             schema: dict[str, Any] | None = None) -> T:
        """Ask until ``accept(content)`` returns (it raises ``_Retry`` for a malformed answer)."""
        self.config.check()
        key = self.cache_key(messages, schema)
        cached = self._cache_get(key)
        if cached is not None:
            try:
                return accept(cached)
            except _Retry:
                pass  # an entry that no longer validates is refetched
        fmt = self.config.response_format
        last = "no answer"
        tries = self.config.retries + 1
        for attempt in range(tries):
            if attempt:
                time.sleep(min(self.config.max_backoff_s, self.config.backoff_s * 2 ** (attempt - 1)))
            try:
                response = self._post(self._body(messages, fmt, schema))
                content = self._content(response)
                result = accept(content)
            except _HTTPClientError as exc:
                if exc.code == 400 and fmt == "json_schema" and re.search(r"response_format|json_schema|schema",
                                                                          exc.text, re.I):
                    fmt = "json_object"  # an older server without structured output: ask for plain JSON
                    last = f"HTTP 400 {exc.text}"
                    continue
                raise UserError(f"the language model at {self._url()} rejected the request "
                                f"(HTTP {exc.code}): {exc.text or 'no details'}") from None
            except _Retry as exc:
                last = str(exc)
                continue
            self._cache_put(key, content)
            return result
        raise UserError(f"the language model at {self._url()} gave no usable answer after {tries} "
                        f"tr{'y' if tries == 1 else 'ies'}: {last}")


    def complete(self, prompt: str, system: str | None = None) -> str:
        """One free-text answer to ``prompt`` (temperature 0, cached, retried)."""
        messages = ([{"role": "system", "content": system}] if system else []) + [{"role": "user", "content": prompt}]
        return self.chat(messages, lambda content: content.strip())


class LLMParser(LLMClient):
    """The ``llm`` instruction parser: schema-constrained TaskSpec answers, checked against the scene."""

    name = "llm"

    def _interpret(self, content: str, instruction: str, objects: list[ObjectInfo]) -> TaskSpec:
        text = content.strip()
        fenced = re.match(r"^```(?:json)?\s*(.*?)\s*```$", text, re.S)  # some models fence JSON anyway
        if fenced:
            text = fenced.group(1)
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise _Retry(f"the answer is not valid JSON ({exc.msg})") from None
        if not isinstance(data, dict):
            raise _Retry("the answer is not a JSON object")
        by_id = {o.id: o for o in objects}
        by_name = {o.name.lower(): o.id for o in objects}
        scene = scene_list([o.name for o in objects])

        def resolve(v: Any) -> int:
            if isinstance(v, bool):
                raise _Retry(f"object id {v!r} is not in the scene")
            if isinstance(v, int) and v in by_id:
                return v
            if isinstance(v, str):
                if v.strip().isdigit() and int(v) in by_id:
                    return int(v)
                if v.strip().lower() in by_name:
                    return by_name[v.strip().lower()]
            raise _Retry(f"object id {v!r} is not in the scene")

        problem = data.get("problem")
        if data.get("movable_id") is None:
            if isinstance(problem, str) and problem.strip():
                raise GroundingError(f"the language model could not ground the instruction: "
                                     f"{problem.strip().rstrip('.')}; {scene}")
            raise _Retry("the answer names no movable object and no problem")
        movable = resolve(data["movable_id"])
        rel_ids = data.get("relevant_ids") or []
        if not isinstance(rel_ids, list):
            raise _Retry("relevant_ids is not a list")
        relevant = [resolve(v) for v in rel_ids]
        relation = data.get("relation")
        rel_type = None
        refs: list[int] = []
        if relation is not None:
            if not isinstance(relation, dict) or relation.get("type") not in RELATION_TYPES:
                raise _Retry(f"relation {relation!r} is not one of {', '.join(RELATION_TYPES)}")
            rel_type = relation["type"]
            refs = [resolve(v) for v in relation.get("reference_ids") or []]
            relevant += [r for r in refs if r not in relevant]
        relevant = [r for r in dict.fromkeys(relevant) if r != movable]
        if rel_type is not None and not relevant:
            raise _Retry(f"relation {rel_type} has no reference objects")
        goal = data.get("goal_caption") if isinstance(data.get("goal_caption"), str) else ""
        norm = data.get("normalising_caption") if isinstance(data.get("normalising_caption"), str) else ""
        if rel_type is None and not (goal.strip() and norm.strip()):
            raise _Retry("the answer has neither a relation nor captions")
        try:
            confidence = float(data.get("confidence", 1.0))
        except (TypeError, ValueError):
            confidence = 1.0
        warnings = [f"language model: {problem.strip()}"] if isinstance(problem, str) and problem.strip() else []
        return build_taskspec(instruction, objects, movable, relevant, rel_type, parser=self.name,
                              confidence=confidence, warnings=warnings,
                              goal_caption=goal.strip() or None, normalising_caption=norm.strip() or None,
                              relation_references=[r for r in refs if r != movable] or None)

    def parse(self, instruction: str, objects: list[ObjectInfo], view: object = None) -> TaskSpec:
        return self.chat(build_messages(instruction, objects),
                         lambda content: self._interpret(content, instruction, objects), schema=SCHEMA)


def complete(prompt: str, system: str | None = None, **cfg: Any) -> str:
    """A free-text completion from the configured endpoint (for other stages, e.g. merging captions)."""
    return LLMClient(LLMConfig.make(**cfg)).complete(prompt, system)


class _HTTPClientError(Exception):
    def __init__(self, code: int, text: str) -> None:
        super().__init__(f"HTTP {code} {text}")
        self.code = code
        self.text = text

"""The instruction parsers' configs, apart from the parsers so that building the config tree (and the CLI's
``--help``) imports no parsing code.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, fields
from typing import Any

from dream2real.errors import UserError
from dream2real.utils.config import opt

ENV_BASE_URL = "DREAM2REAL_LLM_BASE_URL"
ENV_MODEL = "DREAM2REAL_LLM_MODEL"
ENV_CACHE = "DREAM2REAL_LLM_CACHE"


def default_cache_dir() -> str:
    root = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(root, "dream2real", "llm")


@dataclass
class LLMConfig:
    base_url: str | None = opt(None, "endpoint base URL, e.g. http://localhost:8080/v1 (else $DREAM2REAL_LLM_BASE_URL)",
                               flag="--llm-base-url", metavar="URL")
    model: str | None = opt(None, "model name (else $DREAM2REAL_LLM_MODEL)", flag="--llm-model", metavar="NAME")
    api_key_env: str = "OPENAI_API_KEY"  # the key is read from this variable; none is sent if unset
    timeout_s: float = opt(60.0, "seconds per request", flag="--llm-timeout", metavar="S")
    retries: int = 3  # further tries after the first, for timeouts, 429/5xx and malformed answers
    backoff_s: float = 1.0  # wait before retry k is backoff_s * 2**(k-1), at most max_backoff_s
    max_backoff_s: float = 20.0
    cache_dir: str | None = None  # (else $DREAM2REAL_LLM_CACHE, else ~/.cache/dream2real/llm)
    use_cache: bool = opt(True, "neither read nor write the answer cache", flag="--no-cache")
    response_format: str = "json_schema"  # "json_schema", "json_object" or "none" for servers without it
    max_tokens: int = 800

    @classmethod
    def make(cls, **cfg: Any) -> LLMConfig:
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(cfg) - known)
        if unknown:
            raise UserError(f"unknown llm-parser option(s) {', '.join(unknown)}; known: {', '.join(sorted(known))}")
        c = cls(**cfg)
        c.base_url = c.base_url or os.environ.get(ENV_BASE_URL) or None
        c.model = c.model or os.environ.get(ENV_MODEL) or None
        c.cache_dir = c.cache_dir or os.environ.get(ENV_CACHE) or default_cache_dir()
        if not c.timeout_s > 0 or c.retries < 0:
            raise UserError(f"the llm timeout must be > 0 seconds and retries >= 0 (got {c.timeout_s}, {c.retries})")
        if c.response_format not in ("json_schema", "json_object", "none"):
            raise UserError(f"response_format must be json_schema, json_object or none, not {c.response_format!r}")
        return c

    def check(self) -> None:
        if not self.base_url:
            raise UserError(f"the llm parser needs an endpoint: set ${ENV_BASE_URL} (e.g. http://localhost:8080/v1) "
                            "or pass --llm-base-url")
        if not self.model:
            raise UserError(f"the llm parser needs a model name: set ${ENV_MODEL} or pass --llm-model")


@dataclass
class RulesConfig:
    embedder: str | None = opt(None, "local sentence-embedding model folder (else $DREAM2REAL_TEXT_EMBEDDER)",
                               flag="--embedder", metavar="DIR")
    min_score: float = 0.55  # below this a phrase matches nothing
    weak_score: float = 0.8  # below this a match is reported as weak
    ambiguity_margin: float = 0.04  # two objects this close are a tie: refuse to choose
    close_margin: float = 0.12  # a runner-up this close is mentioned in the warnings
    fix_typos: bool = True

    @classmethod
    def make(cls, **cfg) -> RulesConfig:
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(cfg) - known)
        if unknown:
            raise UserError(f"unknown rules-parser option(s) {', '.join(unknown)}; "
                            f"known: {', '.join(sorted(known))}")
        return cls(**cfg)

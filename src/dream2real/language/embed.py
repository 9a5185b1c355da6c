"""Optional sentence-embedding model for grounding words by meaning ("cup" ~ "mug").

Loaded lazily from a local folder (a transformers model + tokenizer saved with
``save_pretrained``, e.g. a MiniLM sentence encoder) named by config or the
``DREAM2REAL_TEXT_EMBEDDER`` environment variable. Never downloaded. Without
it the rules parser uses spelling similarity and a synonym list only.
"""

from __future__ import annotations

import os
from functools import lru_cache
from pathlib import Path

import numpy as np

from dream2real.errors import UserError, WeightsNotFoundError

ENV_VAR = "DREAM2REAL_TEXT_EMBEDDER"


class TextEmbedder:
    """Mean-pooled, L2-normalised transformer embeddings of short texts."""

    def __init__(self, path: str | Path, low: float = 0.35, high: float = 0.85, max_score: float = 0.8) -> None:
        self.path = Path(path).expanduser()
        # cosine below `low` means unrelated, above `high` means same meaning; the
        # score stays under an exact or synonym match (max_score) so words still win
        self.low, self.high, self.max_score = low, high, max_score
        if not self.path.is_dir():
            raise WeightsNotFoundError(
                f"text-embedding model not found at {self.path} (from --embedder or ${ENV_VAR}); "
                "give a local folder holding a transformers model and tokenizer (save_pretrained), "
                f"or unset {ENV_VAR} to ground by spelling and synonyms only"
            )
        try:
            import torch
            from transformers import AutoModel, AutoTokenizer
        except ImportError:
            raise UserError("the text embedder needs transformers: pip install 'dream2real[clip]'") from None
        try:
            self.tokenizer = AutoTokenizer.from_pretrained(str(self.path), local_files_only=True)
            self.model = AutoModel.from_pretrained(str(self.path), local_files_only=True).eval()
        except (OSError, ValueError, KeyError) as exc:
            raise WeightsNotFoundError(f"cannot load the text-embedding model in {self.path}: "
                                       f"{str(exc).splitlines()[0]}") from None
        self._torch = torch
        self._cache: dict[str, np.ndarray] = {}

    def embed(self, texts: list[str]) -> np.ndarray:
        todo = [t for t in dict.fromkeys(texts) if t not in self._cache]
        if todo:
            torch = self._torch
            batch = self.tokenizer(todo, padding=True, truncation=True, max_length=32, return_tensors="pt")
            with torch.no_grad():
                hidden = self.model(**batch).last_hidden_state
            mask = batch["attention_mask"].unsqueeze(-1).to(hidden.dtype)
            pooled = (hidden * mask).sum(1) / mask.sum(1).clamp(min=1.0)
            pooled = torch.nn.functional.normalize(pooled, dim=-1).numpy()
            for t, v in zip(todo, pooled, strict=True):
                self._cache[t] = v.astype(np.float32)
        return np.stack([self._cache[t] for t in texts])

    def similarity(self, a: str, b: str) -> float:
        va, vb = self.embed([a, b])
        return float(np.dot(va, vb))

    def baseline(self, words: list[str]) -> float:
        """A cosine that unrelated words of this scene already reach (90th percentile of all pairs).

        Some encoders put every text in a narrow cone (cosines of 0.8+ for unrelated
        words); measuring the scene's own spread keeps them from matching everything.
        """
        words = sorted(set(words))
        if len(words) < 3:
            return self.low
        v = self.embed(words)
        cos = v @ v.T
        off = cos[~np.eye(len(words), dtype=bool)]
        return float(max(self.low, np.percentile(off, 90)))

    def word_similarity(self, a: str, b: str, floor: float | None = None) -> float:
        """Cosine mapped to a grounding score in [0, max_score]; at or below ``floor`` it is 0."""
        low = self.low if floor is None else floor
        if low >= self.high:
            return 0.0
        cos = self.similarity(a, b)
        return float(np.clip((cos - low) / (self.high - low), 0.0, 1.0)) * self.max_score


@lru_cache(maxsize=4)
def _load(path: str) -> TextEmbedder:
    return TextEmbedder(path)


def get_embedder(path: str | None) -> TextEmbedder | None:
    """The configured embedder (``path`` or $DREAM2REAL_TEXT_EMBEDDER), or None when neither is set."""
    path = path or os.environ.get(ENV_VAR) or None
    if not path:
        return None
    return _load(str(Path(path).expanduser()))

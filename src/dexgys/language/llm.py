"""Guidance from a language model behind any OpenAI-compatible chat endpoint, with the paper's prompts.

Configuration (environment or arguments): DEXGYS_LLM_BASE_URL (e.g. http://localhost:8000/v1),
DEXGYS_LLM_MODEL, DEXGYS_LLM_API_KEY (optional). Answers are cached on disk keyed by the prompt, so a
rebuilt dataset asks the model nothing twice.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
import urllib.error
import urllib.request
from dataclasses import dataclass, field
from pathlib import Path

import platformdirs

from dexgys.atomic import write_json_atomic
from dexgys.language.guidance import GuidanceError

# The paper's prompts (appendix, "Prompt of LLM"), verbatim.
SYSTEM_PROMPT = (
    "You are an assistant in creating language instruction, aimed at guiding robot on how to grasp objects. "
    "Given a brief instruction and a fine-gained interaction information. Your task is generate a natural and "
    "more informative instruction. The instruction should start with the given brief instruction, which is "
    "limited in a sentence and about 10-15 words."
)


def user_prompt(brief: str, contact_information: str) -> str:
    """The paper's user prompt: 'Brief instruction: To use a mug. Hand-object interaction information: ...'."""
    brief = brief.rstrip(".")
    return f"Brief instruction: {brief}. Hand-object interaction information: {contact_information} "


@dataclass
class LLMClient:
    """A chat-completions client with an on-disk cache, timeouts and bounded retries."""

    base_url: str
    model: str
    api_key: str | None = None
    timeout: float = 30.0
    retries: int = 3
    backoff: float = 1.0
    temperature: float = 0.7
    cache_dir: Path = field(default_factory=lambda: Path(platformdirs.user_cache_dir("dexgys")) / "llm")

    @classmethod
    def from_env(cls, **overrides) -> LLMClient:
        """Build a client from DEXGYS_LLM_BASE_URL / DEXGYS_LLM_MODEL / DEXGYS_LLM_API_KEY."""
        base = overrides.pop("base_url", None) or os.environ.get("DEXGYS_LLM_BASE_URL")
        model = overrides.pop("model", None) or os.environ.get("DEXGYS_LLM_MODEL")
        if not base or not model:
            raise GuidanceError(
                "the LLM guidance backend needs DEXGYS_LLM_BASE_URL and DEXGYS_LLM_MODEL "
                "(an OpenAI-compatible endpoint); use the offline generator otherwise"
            )
        key = overrides.pop("api_key", None) or os.environ.get("DEXGYS_LLM_API_KEY")
        return cls(base_url=base, model=model, api_key=key, **overrides)

    def _key(self, system: str, user: str) -> str:
        payload = json.dumps([self.base_url.rstrip("/"), self.model, self.temperature, system, user])
        return hashlib.sha256(payload.encode()).hexdigest()

    def _cached(self, key: str) -> str | None:
        path = self.cache_dir / f"{key}.json"
        if path.is_file():
            try:
                return json.loads(path.read_text())["text"]
            except (ValueError, KeyError):
                return None  # a damaged entry is asked again and rewritten
        return None

    def _store(self, key: str, text: str, user: str) -> None:
        write_json_atomic(self.cache_dir / f"{key}.json", {"model": self.model, "prompt": user, "text": text})

    def chat(self, system: str, user: str) -> str:
        """The model's answer to (system, user), from the cache when it has been asked before."""
        key = self._key(system, user)
        hit = self._cached(key)
        if hit is not None:
            return hit
        url = self.base_url.rstrip("/") + "/chat/completions"
        body = json.dumps(
            {
                "model": self.model,
                "temperature": self.temperature,
                "messages": [{"role": "system", "content": system}, {"role": "user", "content": user}],
            }
        ).encode()
        headers = {"Content-Type": "application/json"}
        if self.api_key:
            headers["Authorization"] = f"Bearer {self.api_key}"
        last: Exception | None = None
        for attempt in range(self.retries + 1):
            req = urllib.request.Request(url, data=body, headers=headers, method="POST")
            try:
                with urllib.request.urlopen(req, timeout=self.timeout) as resp:
                    data = json.loads(resp.read().decode())
                text = str(data["choices"][0]["message"]["content"]).strip().strip('"').strip()
                if not text:
                    raise GuidanceError(f"{url} answered with an empty message")
                self._store(key, text, user)
                return text
            except urllib.error.HTTPError as exc:
                last = exc
                if exc.code < 500 and exc.code != 429:  # client errors will not heal by retrying
                    raise GuidanceError(
                        f"LLM endpoint {url} refused the request: HTTP {exc.code} {exc.reason}"
                    ) from None
            except (urllib.error.URLError, TimeoutError, ConnectionError, OSError) as exc:
                last = exc
            except (ValueError, KeyError, IndexError, TypeError) as exc:
                raise GuidanceError(f"LLM endpoint {url} sent a malformed answer: {exc}") from None
            if attempt < self.retries:
                time.sleep(self.backoff * (2**attempt))
        raise GuidanceError(f"LLM endpoint {url} unreachable after {self.retries + 1} tries: {last}")

    def guidance(self, brief: str, contact_information: str) -> str:
        """A fine-grained sentence from the brief and the contact descriptor, with the paper's prompts."""
        return self.chat(SYSTEM_PROMPT, user_prompt(brief, contact_information))

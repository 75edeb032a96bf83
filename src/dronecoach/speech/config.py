"""Experiment-file settings of the voice channel (cheap to import: pydantic and stdlib only).

The experiment config's `channel` is a union discriminated on `kind`; this is the "voice"
member. Paths are resolved against the experiment file's folder by `build_voice_channel`.
"""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator

_LANG = re.compile(r"^[a-z]{2,3}([-_][A-Za-z0-9]+)*$")


class VoiceChannelConfig(BaseModel):
    """Spoken advice: a random recording of the intended command, recognised and matched."""

    model_config = ConfigDict(extra="forbid")

    kind: Literal["voice"] = "voice"
    language: str = Field("en", description="'en', 'es', another dictionary language, or 'mix'")
    corpus: Path | None = Field(
        None, description="clip set LANG/COMMAND/*.wav or built corpus root; None: synthesised"
    )
    dictionary: Path | None = Field(None, description="TOML merged onto the built-in one")
    recognizer: Literal["pocketsphinx", "whisper", "auto"] = Field(
        "auto",
        description="pocketsphinx (grammar + phone loop), whisper (Whisper base, the paper's "
        "free-recogniser route) or auto (the measured best, today whisper: docs/voice.md)",
    )
    decoding: Literal["grammar", "free"] = "grammar"
    matcher: Literal["phoneme", "text"] = "phoneme"
    snr_db: float | None = Field(
        None, description="noise level in dB SNR; None: the corpus as it is (40 dB floor)"
    )
    threshold: float = Field(
        0.5, description="reject utterances whose acoustic confidence is below this"
    )
    max_clip_seconds: float = Field(
        10.0, gt=0, description="longest utterance accepted; longer recordings are bad audio"
    )
    cache_dir: Path | None = Field(None, description="default: $DRONECOACH_CACHE or ~/.cache")
    on_bad_audio: Literal["skip", "error"] = "skip"
    seed: int = Field(0, description="seed of synthesis and added noise")

    @field_validator("language")
    @classmethod
    def _language(cls, v: str) -> str:
        if v != "mix" and not _LANG.match(v):
            raise ValueError(f"language {v!r} must be a code such as 'en' or 'es', or 'mix'")
        return v

    @field_validator("snr_db")
    @classmethod
    def _snr(cls, v: float | None) -> float | None:
        if v is not None and not -20.0 <= v <= 80.0:
            raise ValueError(f"snr_db {v} is outside -20..80 dB (or leave it unset for none)")
        return v

    @field_validator("threshold")
    @classmethod
    def _threshold(cls, v: float) -> float:
        if not 0.0 <= v <= 1.0:
            raise ValueError(f"threshold {v} must be within 0..1 (confidence of a match)")
        return v


def default_cache_dir() -> Path:
    """$DRONECOACH_CACHE, else $XDG_CACHE_HOME/dronecoach, else ~/.cache/dronecoach."""
    if env := os.environ.get("DRONECOACH_CACHE"):
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "dronecoach"

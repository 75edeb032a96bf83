"""Whisper base (multilingual, CTranslate2 via faster-whisper) as a free recogniser.

The paper's route: the recogniser transcribes freely (it knows nothing of the domain; the
language is forced to the dictionary language), and the domain matcher turns its words into
phonemes and a command (`pipeline`). What is kept per clip (`Hypothesis`): the best text, the
other beams' texts (n-best: `num_hypotheses` of CTranslate2's beam search), the length-
normalised log-probability of the best text and the no-speech probability.

Decoding is greedy-bounded: temperature 0 (no sampling fallback: with it a few clips looped,
"bien, bien, bien", for 6-13 s) and at most MAX_NEW_TOKENS tokens (a command is 1-4 tokens).
Clips are decoded in batches (`decode_many`): one encoder call and one beam search for up to
BATCH clips. The encoder sees the clip padded to `window` seconds of mel frames; Whisper was
trained on 30 s windows, so the window (`TUNED_WINDOW` per language, else `WINDOW_SECONDS`)
is what decides cost and quality (measured in docs/voice.md). faster_whisper / ctranslate2 are imported only when a clip is decoded.
"""

from __future__ import annotations

import hashlib
from functools import cached_property, lru_cache
from pathlib import Path

import numpy as np

from dronecoach.speech.dictionary import Dictionary
from dronecoach.speech.recognizer import Hypothesis

FASTER_WHISPER = "1.2.1"  # the version pinned in pyproject (part of the fingerprint)
MAX_NEW_TOKENS = 12
BEAM = 3  # beams (and n-best kept): agreement of the beams is confidence evidence
BATCH = 8
WINDOW_SECONDS = 10.0  # 30 s (Whisper's training window) cost ~4x the CPU per clip
# The window per language, chosen on the tuning sets only (every 4th clip of the 40 dB corpus
# + the tuning rejection set, prompt "phrases"; `benchmarks/bench_whisper.py --window 4 6 10
# --fit`, docs/voice.md): closest-phrase accuracy / false rejection + false acceptance at the
# fitted threshold, en 91.5 / 16.9 (4 s), 96.6 / 9.0 (6 s), 98.3 / 5.6 % (10 s); es 88.1 / 3.9,
# 94.9 / 4.4, 93.2 / 5.6 %. English keeps 10 s; Spanish takes 6 s (as good, and cheaper).
TUNED_WINDOW: dict[str, float] = {"en": 10.0, "es": 6.0}
THREADS = 2
DECODE_VERSION = 1  # bump when what is decoded or stored changes (invalidates caches)
# Initial prompt: None (plain transcription), "phrases" (the dictionary's phrases of the
# language listed before the clip, which primes the model towards them), "names" (only each
# command's first phrase, the paper's names: a quarter of the tokens, so a cheaper decoder
# pass) or "context" (a sentence in the language saying what is spoken, no command list:
# no phrase to copy).
PROMPTS = (None, "phrases", "names", "context")
CONTEXT = {"en": "Short spoken commands to a drone.", "es": "Órdenes cortas habladas a un dron."}
# Chosen on the tuning sets only (false rejection + false acceptance, docs/voice.md): the
# phrases prompt helps both languages (tuning 40 dB every 4th + tuning rejection, false
# rejection + false acceptance: en 3.4 + 2.2 % against 11.9 + 1.1 % without, es 3.4 + 2.2 %
# against 6.8 + 8.9 %).
TUNED_PROMPT: dict[str, str | None] = {"en": "phrases", "es": "phrases"}


@lru_cache(maxsize=2)
def _load(model_dir: str, threads: int):
    from faster_whisper import WhisperModel

    # A local folder only: a model name would mean a hub download.
    return WhisperModel(model_dir, device="cpu", compute_type="int8", cpu_threads=threads)


class WhisperRecognizer:
    """One language's free transcription with Whisper base; `decode` is deterministic."""

    def __init__(
        self,
        dictionary: Dictionary,
        lang: str,
        prompt: str | None = None,
        window: float | None = None,
        cache_dir: Path | None = None,
    ):
        if prompt not in PROMPTS:
            raise ValueError(f"prompt must be one of {PROMPTS}")
        dictionary.require(lang)
        self.dictionary, self.lang, self.prompt = dictionary, lang, prompt
        self.window = TUNED_WINDOW.get(lang, WINDOW_SECONDS) if window is None else window
        self.text_lang = lang
        self.cache_dir = cache_dir

    @cached_property
    def fingerprint(self) -> str:
        from dronecoach.speech import model_files

        h = hashlib.sha256()
        h.update(
            f"whisper {model_files.fingerprint()} faster-whisper {FASTER_WHISPER} "
            f"{self.lang} beam{BEAM} max{MAX_NEW_TOKENS} window{self.window:g} "
            f"prompt={self.prompt} v{DECODE_VERSION}".encode()
        )
        if self.prompt:
            h.update(self._prompt_text.encode())
        return h.hexdigest()[:24]

    @cached_property
    def _prompt_text(self) -> str:
        entries = self.dictionary.entries(self.lang)
        if self.prompt == "context":
            return CONTEXT.get(self.lang, "")
        if self.prompt == "names":
            first: dict[str, str] = {}
            for command, phrase in entries:
                first.setdefault(command, phrase)
            entries = list(first.items())
        return ", ".join(dict.fromkeys(p for _, p in entries)) + "."

    @cached_property
    def _model(self):
        from dronecoach.speech import model_files

        return _load(str(model_files.model_dir(self.cache_dir)), THREADS)

    @cached_property
    def _prompt_tokens(self) -> list[int]:
        from faster_whisper.tokenizer import Tokenizer

        m = self._model
        tok = Tokenizer(m.hf_tokenizer, True, task="transcribe", language=self.lang)
        self._tokenizer = tok
        out: list[int] = []
        if self.prompt:
            out += [tok.sot_prev, *tok.encode(" " + self._prompt_text.strip())]
        return [*out, *tok.sot_sequence, tok.no_timestamps]

    def _features(self, samples: np.ndarray) -> np.ndarray:
        """Log-mel frames of the clip zero-padded (in audio) to the window, as Whisper's own
        pre-processing pads a short segment."""
        x = np.asarray(samples)
        x = x.astype(np.float32) / 32768.0 if x.dtype == np.int16 else x.astype(np.float32)
        n = int(self.window * 100)
        x = np.pad(x[: n * 160], (0, max(0, n * 160 - len(x))))
        return self._model.feature_extractor(x, padding=0)[:, :n]

    def decode(self, samples: np.ndarray, kind: str | None = None) -> Hypothesis:
        """Hypothesis of one clip (16 kHz mono, int16 or float); `kind` is not used (the
        recogniser is free; the matcher restricts)."""
        return self.decode_many([samples])[0]

    def decode_many(self, clips: list[np.ndarray]) -> list[Hypothesis]:
        """Hypotheses of many clips, BATCH at a time (same results as one by one)."""
        import ctranslate2

        out: list[Hypothesis] = []
        prompt = self._prompt_tokens
        tok = self._tokenizer
        model = self._model.model
        for i in range(0, len(clips), BATCH):
            chunk = clips[i : i + BATCH]
            feats = np.stack([self._features(c) for c in chunk])
            enc = model.encode(ctranslate2.StorageView.from_array(feats), to_cpu=True)
            res = model.generate(
                enc, [prompt] * len(chunk), beam_size=BEAM, num_hypotheses=BEAM,
                max_length=len(prompt) + MAX_NEW_TOKENS, return_scores=True,
                return_no_speech_prob=True, suppress_blank=True, sampling_temperature=1.0,
                sampling_topk=1,
            )  # fmt: skip
            for c, r in zip(chunk, res, strict=True):
                texts = [tok.decode([t for t in s if t < tok.eot]).strip() for s in r.sequences_ids]
                score = float(r.scores[0]) if r.scores else None
                out.append(
                    Hypothesis(
                        texts[0] if texts else "", tuple(texts[1:]), self.lang,
                        frames=len(c) // 160, logprob=score, no_speech=float(r.no_speech_prob),
                    )
                )  # fmt: skip
        return out

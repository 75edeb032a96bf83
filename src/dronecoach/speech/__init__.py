"""The voice channel: spoken advice through offline recognition and domain matching.

Modules: `pipeline` (one utterance -> `Understanding`: the API `listen`, the channel and the
browser use), `audio` (reading and checking audio), `dictionary` (the domain phrases),
`espeak`/`phonemes` (text to phonemes), `lexicon` (pronunciations), `recognizer`
(pocketsphinx: grammar or free LM, plus the phone loop), `whisper` (Whisper base, free
transcription: the paper's route) with `model_files` (its hash-checked model), `harness`
(clips -> cached hypotheses -> results, for the channel and the reports), `matcher` (text and phone
hypotheses to phrases), `confidence` (acoustic confidence), `corpus` (recordings),
`evaluation`/`protocol` (tuning, held-out, conditions and rejection sets), `report`.
`config` holds the experiment-file model and imports nothing heavy.
"""

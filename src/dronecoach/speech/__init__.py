"""The voice channel: spoken advice through offline recognition and domain matching.

Modules: `dictionary` (the domain phrases), `espeak`/`phonemes` (text to phonemes),
`matcher` (hypothesis to command), `corpus` (recordings), `recognizer` (pocketsphinx),
`channel` (the ChannelTable an experiment uses), `report` and `cli`. `config` holds the
experiment-file model and imports nothing heavy.
"""

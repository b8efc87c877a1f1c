"""Music analysis: loading, beats/downbeats/tempo, features, and the built-in demo song.

Import the submodules directly (``robodance.audio.analysis``, ``.load``, ``.demo``,
``.beats``); librosa is imported only when an analysis runs.
"""

"""The applications on top of the framework: the CLI and what its commands run.

Training, evaluation, model selection, recordings, benchmarks, metrics and plots. They
use ``swarmkit.core`` and the plugin packages; neither of those imports from here.
"""

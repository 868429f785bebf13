"""PHYRE through the real simulator, which runs in its own Python 3.9 process (see ``bridge``)."""

"""The Control Framework: operator directives -> Network Control Problem -> decomposed node programs."""

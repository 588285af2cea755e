"""The test suite: a folder per package folder, shared helpers in support/."""

"""The participant's session, apart from any front end: the model a person's session flies
(:mod:`.models`), and the trial loop that a window, a script or a network front end drives.
"""

"""The study's figures (`tiltlog plot`, replay/tune --plot, the demo), drawn with matplotlib.

matplotlib is imported only inside these modules, and they only by the commands that draw, so
`tiltlog --help` and every other command start without it.
"""

"""What both pipelines share: the stages and their variables, the alarm rules, the false-alarm budget and
its calibration, the naming of channels and components, the result of a run.
"""

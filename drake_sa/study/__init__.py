"""The paper's study: planning the trials, running them (process pool or Ray, journaled),
reporting.
"""

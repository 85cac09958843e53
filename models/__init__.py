"""The shipped agents, installed with the package: one folder each (model.zip, vecnormalize.pkl, config.json,
README.md), loaded by name with `baselines.learning.agents.load_agent("iiwa14-reach-random")`."""

"""The sub-agents of the workflow (design.md) as the cell knows them."""

# The arms of the YuMi, by the layout's name for each side.
AGENT_ARMS = {"YuMiR": "right", "YuMiL": "left"}
# The only sub-agent that is not an arm; it takes its pieces from warehouses no arm uses (thesis §4.3:
# the label warehouse is doubled, one for the robot and one for the human).
HUMAN = "Human"

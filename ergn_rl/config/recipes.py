"""Recipe names as runs recorded them and as the reports show them.

| recorded ``recipe_name``      | shown as        | why                                         |
|-------------------------------|-----------------|---------------------------------------------|
| ``default``                   | ``base``        | the base recipe's name before it was renamed |
| ``None``, ``unnamed``         | (no tag)        | runs older than recipes                     |
| anything else                 | itself          |                                             |

    >>> recipe_of("default"), recipe_of("guide_margin"), recipe_of(None)
    ('base', 'guide_margin', None)
"""

from __future__ import annotations

#: names runs recorded before a recipe was renamed -> its name today
RENAMED = {"default": "base"}
#: what runs older than recipes recorded (or lack), and the recipe a report gives their labels
UNTAGGED = "unnamed"
PRE_RECIPE = (None, UNTAGGED)


def recipe_of(recorded: str | None) -> str | None:
    """The recipe a run was trained with, by today's name, from its recorded ``recipe_name``;
    ``None`` for a run older than recipes."""
    if recorded in PRE_RECIPE:
        return None
    return RENAMED.get(recorded, recorded)

"""A registry of named model classes (gravity models, climber profiles): one instance a class,
unique names and unique integer codes (the code is the branch of the class's compiled dispatch)."""
from __future__ import annotations


class Registry(dict):
    """name -> instance of a registered class.

    ``what``: what a member is, for messages ("gravity model"); ``key``: the scene key that names
    one ("gravity.model"); ``plural``: the word for the list of names in a message ("models")."""

    def __init__(self, what: str, key: str, plural: str):
        super().__init__()
        self.what, self.key, self.plural = what, key, plural

    def register(self, member_class):
        """Add a class (its name and code must be new); returns the class, so it can decorate."""
        member = member_class()
        if member.name in self or any(m.code == member.code for m in self.values()):
            raise ValueError(f"{self.what} {member.name!r} (code {member.code}): name or code already registered")
        self[member.name] = member
        return member_class

    def named(self, name):
        """The registered member called ``name``; an unknown name is an error, never a default."""
        try:
            return self[name]
        except KeyError:
            raise ValueError(f"{self.key} = {name!r}: unknown; {self.plural}: {', '.join(self)}") from None

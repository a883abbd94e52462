from __future__ import annotations

from server.core.errors import Conflict, NotFound


class ClassNotFound(NotFound):
    default_detail = "Class not found"


class ClassNameTaken(Conflict):
    default_detail = "A class with this name already exists in this school"


class AlreadyMember(Conflict):
    default_detail = "The user is already a member of this class"


class NotAMember(NotFound):
    default_detail = "The user is not a member of this class"

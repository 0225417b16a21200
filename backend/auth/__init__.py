"""Users, roles, log-in tokens and the role check of every route (see ``docs/service.md``)."""

"""MAVLink: the typed vocabulary (:mod:`.messages`, pure), the one pymavlink boundary
(:mod:`.codec`) and the motor wire convention and identities (:mod:`.motors`, pure)."""

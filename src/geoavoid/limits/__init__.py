"""What bounds the step's joint velocity.

The joint box (:mod:`.joint_box`) and the distance rows (:mod:`.distance_rows`: one compiled formula per form,
and a registry of forms).
"""

"""The projection chooser: a Geometry Nodes modifier whose X, Y, Z inputs name attributes.

The node group "Torus Projection" sets every point's position to (X, Y, Z), where each input is
a FLOAT field the modifier reads from a named attribute (``default_attribute_name`` makes the
modifier panel show Blender's own attribute picker). Changing an input re-evaluates instantly
and never touches the stored data, on the cloud and the mesh alike. For clouds (no faces) the
group can also turn the vertices into points with a radius, because Blender does not draw or
render loose vertices in Object Mode.
"""
from __future__ import annotations

import bpy
import numpy as np

from . import material

#: Name of the node group and of the modifier that uses it.
NODE_GROUP_NAME = "Torus Projection"
MODIFIER_NAME = "Torus Projection"
# Bumped whenever the group's layout changes; an older group in a .blend file is rebuilt.
_GROUP_VERSION = 1
_VERSION_KEY = "torus_mesh_node_group_version"
AXES = ("X", "Y", "Z")
_DEFAULT_ATTRIBUTES = ("x", "y", "z")


def _socket(group, name, in_out):
    for item in group.interface.items_tree:
        if getattr(item, "item_type", "SOCKET") == 'SOCKET' and item.in_out == in_out \
                and item.name == name:
            return item
    return None


def ensure_node_group():
    """The "Torus Projection" geometry node group, built on first use.

    Inputs: Geometry; X, Y, Z (float fields, default attributes x, y, z); Show as Points
    (bool); Point Radius (float). Output: Geometry with positions (X, Y, Z), and, when Show as
    Points is on, its vertices as a point cloud of that radius in the "Torus Points" material.
    """
    group = bpy.data.node_groups.get(NODE_GROUP_NAME)
    if group is not None and group.bl_idname == "GeometryNodeTree" \
            and group.get(_VERSION_KEY) == _GROUP_VERSION:
        return group
    if group is None or group.bl_idname != "GeometryNodeTree":
        group = bpy.data.node_groups.new(NODE_GROUP_NAME, "GeometryNodeTree")
    group.nodes.clear()
    group.interface.clear()
    group[_VERSION_KEY] = _GROUP_VERSION
    if hasattr(group, "is_modifier"):
        group.is_modifier = True
    iface = group.interface
    iface.new_socket("Geometry", in_out='INPUT', socket_type='NodeSocketGeometry')
    for axis, default in zip(AXES, _DEFAULT_ATTRIBUTES):
        sock = iface.new_socket(axis, in_out='INPUT', socket_type='NodeSocketFloat')
        sock.description = f"Attribute shown along {axis}"
        # with a default attribute the modifier panel offers Blender's attribute picker
        sock.default_attribute_name = default
    points = iface.new_socket("Show as Points", in_out='INPUT', socket_type='NodeSocketBool')
    points.description = "Turn vertices into points with a radius (for clouds: Blender does " \
                         "not draw loose vertices in Object Mode)"
    points.default_value = False
    radius = iface.new_socket("Point Radius", in_out='INPUT', socket_type='NodeSocketFloat')
    radius.default_value = 0.01
    radius.min_value = 0.0
    iface.new_socket("Geometry", in_out='OUTPUT', socket_type='NodeSocketGeometry')

    nodes, links = group.nodes, group.links
    g_in = nodes.new("NodeGroupInput")
    g_in.location = (-600, 0)
    combine = nodes.new("ShaderNodeCombineXYZ")
    combine.location = (-350, -150)
    set_pos = nodes.new("GeometryNodeSetPosition")
    set_pos.location = (-150, 0)
    to_points = nodes.new("GeometryNodeMeshToPoints")
    to_points.location = (50, -150)
    # points made by geometry nodes do not inherit the object's material: set it explicitly
    points_material = nodes.new("GeometryNodeSetMaterial")
    points_material.location = (250, -150)
    points_material.inputs["Material"].default_value = material.ensure_points_material()
    switch = nodes.new("GeometryNodeSwitch")
    switch.input_type = 'GEOMETRY'
    switch.location = (450, 0)
    g_out = nodes.new("NodeGroupOutput")
    g_out.location = (650, 0)

    links.new(g_in.outputs["Geometry"], set_pos.inputs["Geometry"])
    for i, axis in enumerate(AXES):
        links.new(g_in.outputs[axis], combine.inputs[i])
    links.new(combine.outputs["Vector"], set_pos.inputs["Position"])
    links.new(set_pos.outputs["Geometry"], to_points.inputs["Mesh"])
    links.new(g_in.outputs["Point Radius"], to_points.inputs["Radius"])
    links.new(g_in.outputs["Show as Points"], switch.inputs["Switch"])
    links.new(set_pos.outputs["Geometry"], switch.inputs["False"])
    links.new(to_points.outputs["Points"], points_material.inputs["Geometry"])
    links.new(points_material.outputs["Geometry"], switch.inputs["True"])
    links.new(switch.outputs[0], g_out.inputs["Geometry"])
    return group


def projection_modifier(obj):
    """The object's projection modifier, or None."""
    for mod in obj.modifiers:
        if mod.type == 'NODES' and mod.node_group is not None \
                and mod.node_group.name.startswith(NODE_GROUP_NAME):
            return mod
    return None


def _identifiers(group) -> dict:
    return {name: _socket(group, name, 'INPUT').identifier
            for name in (*AXES, "Show as Points", "Point Radius")}


def set_projection(obj, attribute_names, *, as_points=None, point_radius=None):
    """Show ``obj`` with positions (attribute_names[0], [1], [2]); add the modifier if needed.

    Only the modifier's inputs change: the attributes and the mesh stay as they are.
    ``as_points`` / ``point_radius`` set the display inputs (a new modifier on a mesh without
    faces shows points by default). Returns the modifier.
    """
    if len(attribute_names) != 3:
        raise ValueError("a projection needs exactly three attribute names")
    mod = projection_modifier(obj)
    if mod is None:
        mod = obj.modifiers.new(MODIFIER_NAME, 'NODES')
        mod.node_group = ensure_node_group()
        if as_points is None:  # a new modifier on a cloud: show its vertices as points
            as_points = obj.type == 'MESH' and len(obj.data.polygons) == 0
    ids = _identifiers(mod.node_group)
    for axis, name in zip(AXES, attribute_names):
        mod[ids[axis] + "_use_attribute"] = True
        mod[ids[axis] + "_attribute_name"] = str(name)
    if as_points is not None:
        mod[ids["Show as Points"]] = bool(as_points)
    if point_radius is not None:
        mod[ids["Point Radius"]] = float(point_radius)
    # id-property writes do not tag the depsgraph by themselves
    obj.update_tag()
    if obj.data is not None:
        obj.data.update_tag()
    return mod


def current_projection(obj) -> list[str] | None:
    """The three attribute names the projection modifier shows, or None without one."""
    mod = projection_modifier(obj)
    if mod is None:
        return None
    ids = _identifiers(mod.node_group)
    names = []
    for axis in AXES:
        if not mod.get(ids[axis] + "_use_attribute", False):
            return None
        names.append(str(mod.get(ids[axis] + "_attribute_name", "")))
    return names


def evaluated_positions(obj, depsgraph) -> np.ndarray:
    """(N, 3) float64 positions of ``obj`` after its modifiers (mesh or point-cloud output)."""
    ev = obj.evaluated_get(depsgraph)
    data = ev.data
    if isinstance(data, bpy.types.Mesh) and len(data.vertices):
        co = np.empty(len(data.vertices) * 3, dtype=np.float32)
        data.vertices.foreach_get("co", co)
        return co.reshape(-1, 3).astype(np.float64)
    # A point-cloud result is listed as an instance of the object in the depsgraph; reading it
    # there works in every Blender from 4.2 on (Object.evaluated_geometry exists only from 4.3).
    for instance in depsgraph.object_instances:
        other = instance.object
        if other.type == 'POINTCLOUD' and other.original == obj:
            pos = other.data.attributes["position"]
            co = np.empty(len(pos.data) * 3, dtype=np.float32)
            pos.data.foreach_get("vector", co)
            return co.reshape(-1, 3).astype(np.float64)
    return np.zeros((0, 3))


def bake_projection(obj, depsgraph) -> int:
    """Write the projected positions into the mesh and remove the projection modifier.

    All attributes stay; only ``position`` changes. Returns the number of vertices moved.
    """
    mod = projection_modifier(obj)
    if mod is None:
        return 0
    # evaluate as a mesh (not as points), so the result maps 1:1 onto the vertices
    mod[_identifiers(mod.node_group)["Show as Points"]] = False
    obj.update_tag()
    depsgraph.update()
    positions = evaluated_positions(obj, depsgraph)
    mesh = obj.data
    if len(positions) != len(mesh.vertices):
        raise RuntimeError(f"the projection gives {len(positions)} positions for "
                           f"{len(mesh.vertices)} vertices; cannot bake it")
    mesh.vertices.foreach_set("co", positions.astype(np.float32).reshape(-1))
    obj.modifiers.remove(mod)
    mesh.update()
    return len(positions)

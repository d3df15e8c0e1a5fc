# SPDX-License-Identifier: GPL-3.0-or-later
"""The compositor node group "Sunshift Relight" and the compositor tree that shows one view.

The group recombines the layers of out/layers/<view>.exr with the relight weights as inputs
(DESIGN.md stage 9, thesis Alg. 1):

    out = R · (w_ind · S_ind + w_sky · S_sky + w_sun · V · S_sun)

The weights are RGB (the native relight derives each per channel: the sun and the sky redden near
sunrise and sunset); all 1 and the layers' own V and S_sun give back the photo. For a new sun ω',
V and S_sun are v' and L_sun·max(0, n·ω'): the live relight feeds them as images. The layers are
linear shadings (irradiance / π), so the group works on linear values; the multilayer image's passes
reach the compositor without any colour transform.
"""
import bpy

from . import decompose, importer

GROUP_NAME = "Sunshift Relight"
IMAGE_NODE = "Sunshift Layers"   # names of the nodes this module owns in scene.node_tree
GROUP_NODE = "Sunshift Relight"
COMPOSITE_NODE = "Sunshift Composite"
VIEWER_NODE = "Sunshift Viewer"
NEW_VISIBILITY_NODE = "Sunshift New Visibility"     # v' for a new sun (live relight)
NEW_SUN_SHADING_NODE = "Sunshift New Sun Shading"   # S_sun' for a new sun (live relight)

# (socket name, socket type, default): the layer inputs, then the weights.
LAYER_INPUTS = (("Reflectance", "NodeSocketColor", (1.0, 1.0, 1.0, 1.0)),
                ("Sun Shading", "NodeSocketColor", (0.0, 0.0, 0.0, 1.0)),
                ("Sky Shading", "NodeSocketColor", (0.0, 0.0, 0.0, 1.0)),
                ("Indirect Shading", "NodeSocketColor", (0.0, 0.0, 0.0, 1.0)),
                ("Visibility", "NodeSocketFloat", 1.0))
WEIGHT_INPUTS = (("w_sun", "NodeSocketColor", (1.0, 1.0, 1.0, 1.0)),
                 ("w_sky", "NodeSocketColor", (1.0, 1.0, 1.0, 1.0)),
                 ("w_ind", "NodeSocketColor", (1.0, 1.0, 1.0, 1.0)))
# Group input -> the multilayer image's pass (decompose.RGB_LAYERS / VALUE_LAYERS).
PASS_OF_INPUT = {"Reflectance": "reflectance", "Sun Shading": "sun_shading", "Sky Shading": "sky_shading",
                 "Indirect Shading": "indirect_shading", "Visibility": "visibility"}


def _math(tree, blend_type, a, b, location):
    """A MixRGB node computing `a <blend_type> b` (Fac 1, no clamp); returns its output socket.
    3.4's compositor has no vector-math node, and MixRGB takes scalars as grey colours."""
    node = tree.nodes.new("CompositorNodeMixRGB")
    node.blend_type = blend_type
    node.use_clamp = False
    node.use_alpha = False
    node.inputs[0].default_value = 1.0
    node.location = location
    tree.links.new(a, node.inputs[1])
    tree.links.new(b, node.inputs[2])
    return node.outputs[0]


def _group_sockets(group, in_out):
    """The group's interface sockets; Blender 4.0 moved NodeTree.inputs/outputs to .interface."""
    if hasattr(group, "interface"):
        return [i for i in group.interface.items_tree if i.item_type == "SOCKET" and i.in_out == in_out]
    return list(group.inputs if in_out == "INPUT" else group.outputs)


def _socket_type(socket):
    return getattr(socket, "socket_type", None) or socket.bl_socket_idname


def _new_group_socket(group, in_out, socket_type, name):
    if hasattr(group, "interface"):
        return group.interface.new_socket(name, in_out=in_out, socket_type=socket_type)
    return (group.inputs if in_out == "INPUT" else group.outputs).new(socket_type, name)


def relight_group():
    """The node group "Sunshift Relight", created once (re-created if its interface was edited
    away). Returns the group."""
    group = bpy.data.node_groups.get(GROUP_NAME)
    wanted = [(name, socket_type) for name, socket_type, _ in LAYER_INPUTS + WEIGHT_INPUTS]
    if group is not None and group.bl_idname == "CompositorNodeTree" and \
            [(s.name, _socket_type(s)) for s in _group_sockets(group, "INPUT")] == wanted and \
            [s.name for s in _group_sockets(group, "OUTPUT")] == ["Image"]:
        return group
    if group is not None:  # a stale or foreign group of that name: replace its contents
        group.name = GROUP_NAME + " (old)"
    group = bpy.data.node_groups.new(GROUP_NAME, "CompositorNodeTree")
    for name, socket_type, default in LAYER_INPUTS + WEIGHT_INPUTS:
        socket = _new_group_socket(group, "INPUT", socket_type, name)
        socket.default_value = default
        if socket_type == "NodeSocketFloat":
            socket.min_value = 0.0
    _new_group_socket(group, "OUTPUT", "NodeSocketColor", "Image")
    nodes = group.nodes
    inputs = nodes.new("NodeGroupInput")
    inputs.location = (-800, 0)
    outputs = nodes.new("NodeGroupOutput")
    outputs.location = (600, 0)
    i = inputs.outputs
    sun = _math(group, "MULTIPLY", i["Visibility"], i["Sun Shading"], (-500, 200))   # V · S_sun
    sun = _math(group, "MULTIPLY", i["w_sun"], sun, (-300, 200))                    # w_sun · V · S_sun
    sky = _math(group, "MULTIPLY", i["w_sky"], i["Sky Shading"], (-300, 0))         # w_sky · S_sky
    ind = _math(group, "MULTIPLY", i["w_ind"], i["Indirect Shading"], (-300, -200))  # w_ind · S_ind
    shading = _math(group, "ADD", ind, sky, (-100, -100))
    shading = _math(group, "ADD", shading, sun, (100, 0))
    relit = _math(group, "MULTIPLY", i["Reflectance"], shading, (300, 0))           # R · (...)
    group.links.new(relit, outputs.inputs["Image"])
    return group


def _node(tree, name, node_type, location):
    node = tree.nodes.get(name)
    if node is not None and node.bl_idname != node_type:
        tree.nodes.remove(node)
        node = None
    if node is None:
        node = tree.nodes.new(node_type)
        node.name = node.label = name
        node.location = location
    return node


def build_tree(scene, image):
    """Shows `image` (a layers datablock from decompose.load_layers) through the group in the
    scene's compositor: an Image node, the group, a Composite and a Viewer node, all named
    "Sunshift ..."; other nodes of the artist's tree are left alone, weights already set on the
    group node are kept. Returns the group node."""
    if image is None or decompose.PROP_VIEW not in image:
        raise ValueError("no Sunshift layers image: run Decompose or Load Layers first")
    if not scene.use_nodes:
        # Blender fills a new tree with Render Layers -> Composite; the Render Layers node would
        # make every compositor update render the 3D scene first. A tree the artist already uses
        # is left as it is.
        scene.use_nodes = True
        for node in list(scene.node_tree.nodes):
            scene.node_tree.nodes.remove(node)
    scene.render.use_compositing = True
    tree = scene.node_tree
    source = _node(tree, IMAGE_NODE, "CompositorNodeImage", (-400, 0))
    source.image = image
    group_node = _node(tree, GROUP_NODE, "CompositorNodeGroup", (0, 0))
    group_node.node_tree = relight_group()
    # One Composite node counts; reuse the artist's if there is one.
    composite = next((n for n in tree.nodes if n.bl_idname == "CompositorNodeComposite"), None) or \
        _node(tree, COMPOSITE_NODE, "CompositorNodeComposite", (300, 0))
    composite.use_alpha = False
    viewer = _node(tree, VIEWER_NODE, "CompositorNodeViewer", (300, -200))
    for name, pass_name in PASS_OF_INPUT.items():
        output = source.outputs.get(pass_name)
        if output is None:  # Blender could not read the file's layers
            raise ValueError(f"{image.filepath}: Blender sees no '{pass_name}' layer in this image")
        tree.links.new(output, group_node.inputs[name])
    tree.links.new(group_node.outputs["Image"], composite.inputs["Image"])
    tree.links.new(group_node.outputs["Image"], viewer.inputs["Image"])
    # The composite's frame is the render resolution (Blender scales or crops to it).
    scene.render.resolution_x, scene.render.resolution_y = image[decompose.PROP_RESOLUTION]
    scene.render.resolution_percentage = 100
    return group_node


def _rgba(value):
    values = [float(value)] * 3 if isinstance(value, (int, float)) else [float(c) for c in value]
    return (*values, 1.0)


def set_weights(group_node, w_sun, w_sky, w_ind):
    """Sets the weight inputs of a "Sunshift Relight" group node (each a number or RGB)."""
    for name, value in (("w_sun", w_sun), ("w_sky", w_sky), ("w_ind", w_ind)):
        group_node.inputs[name].default_value = _rgba(value)


def has_tree(scene):
    """True if the scene's compositor holds the Sunshift nodes (Build Compositor ran)."""
    tree = scene.node_tree if scene.use_nodes else None
    return tree is not None and tree.nodes.get(GROUP_NODE) is not None and tree.nodes.get(IMAGE_NODE) is not None


def use_new_sun(scene, visibility_image, sun_shading_image, weights):
    """Feeds the group the new sun's v' and S_sun' images instead of the layers' V and S_sun, and
    the native weights (dict sun / sky / indirect, RGB each)."""
    tree = scene.node_tree
    group_node = tree.nodes[GROUP_NODE]
    for name, image, socket, y in ((NEW_VISIBILITY_NODE, visibility_image, "Visibility", -350),
                                   (NEW_SUN_SHADING_NODE, sun_shading_image, "Sun Shading", -550)):
        node = _node(tree, name, "CompositorNodeImage", (-400, y))
        node.image = image
        tree.links.new(node.outputs["Image"], group_node.inputs[socket])
    set_weights(group_node, weights["sun"], weights["sky"], weights["indirect"])


def show_view(scene, view):
    """Switches to `view`: its layers image in the Sunshift compositor nodes (if built) and its
    camera as the scene camera (if imported). Unknown views change nothing."""
    image = bpy.data.images.get(decompose.layer_image_name(view))
    tree = scene.node_tree if scene.use_nodes else None
    if image is not None and tree is not None and tree.nodes.get(IMAGE_NODE) is not None:
        build_tree(scene, image)
    camera = bpy.data.objects.get(view)
    if camera is not None and camera.type == "CAMERA" and importer.PROP_RESOLUTION in camera:
        importer.use_view(scene, camera)

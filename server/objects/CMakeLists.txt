#server / objects / : the map's object layer (merged static objects, tracked people), plain C++ on
#the detectors' types (paintbrush::object_layer).
add_library(paintbrush_object_layer STATIC object_layer.cc)
    target_link_libraries(paintbrush_object_layer PUBLIC paintbrush::objects PRIVATE
                              paintbrush_warnings paintbrush_optimise)
        add_library(paintbrush::object_layer ALIAS paintbrush_object_layer)

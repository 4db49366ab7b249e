# Command-line tools: ffmodel (the model lab). ffctl will join here.
add_subdirectory(ffmodel)

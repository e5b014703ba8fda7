add_subdirectory(geometry)
add_subdirectory(drivers)
add_subdirectory(sim)
add_subdirectory(service)

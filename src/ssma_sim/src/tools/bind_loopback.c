/* LD_PRELOAD shim: sockets bound to "any address" are bound to the loopback address instead.
 *
 * ROS 1 has no authentication: whoever reaches a node's XML-RPC port can tell it to connect
 * to a publisher of their own (publisherUpdate), e.g. of /cmd_drive. rospy binds its servers
 * to loopback when ROS_IP is a loopback address, roscpp binds its TCPROS server so, but
 * roscpp's XML-RPC server (xmlrpcpp) always binds INADDR_ANY and has no option to do
 * otherwise. scripts/env.sh preloads this library while ROS_IP is a loopback address, so that
 * every node of the workspace (and the master) listens on 127.0.0.1 only. */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <netinet/in.h>
#include <string.h>
#include <sys/socket.h>

typedef int (*bind_fn)(int, const struct sockaddr*, socklen_t);

int bind(int fd, const struct sockaddr* addr, socklen_t len) {
  static bind_fn real_bind = 0;
  if (!real_bind) real_bind = (bind_fn)dlsym(RTLD_NEXT, "bind");
  if (addr && addr->sa_family == AF_INET && len >= (socklen_t)sizeof(struct sockaddr_in)) {
    struct sockaddr_in a;
    memcpy(&a, addr, sizeof a);
    if (a.sin_addr.s_addr == htonl(INADDR_ANY)) {
      a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
      return real_bind(fd, (const struct sockaddr*)&a, sizeof a);
    }
  } else if (addr && addr->sa_family == AF_INET6 && len >= (socklen_t)sizeof(struct sockaddr_in6)) {
    struct sockaddr_in6 a;
    memcpy(&a, addr, sizeof a);
    if (memcmp(&a.sin6_addr, &in6addr_any, sizeof a.sin6_addr) == 0) {
      a.sin6_addr = in6addr_loopback;
      return real_bind(fd, (const struct sockaddr*)&a, sizeof a);
    }
  }
  return real_bind(fd, addr, len);
}
